//! `host --config host.toml`: a TOML file holding any of `host`'s flags,
//! one key per flag (`bind = "0.0.0.0:7878"`, `allow_origin = ["https://a"]`,
//! `voice_full = true`; `-` or `_` in names). It is turned into flags put
//! before the command line's, so a flag given on the command line wins over
//! the file's (a repeatable one replaces the file's list). An unknown key, a
//! value of the wrong type or one the flag refuses is an error naming the
//! file's line. It reads only that file; it knows `host`'s flags from clap.

use std::ffi::OsString;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use clap::ArgAction;

/// `args` (a whole command line) with a `host … --config FILE` expanded:
/// the file's flags spliced in after `host`, the command line's own after
/// them. Any other command line is returned as it is. `host` is the
/// `host` subcommand's clap command.
pub fn expand(args: Vec<OsString>, host: &clap::Command) -> Result<Vec<OsString>> {
    if args.get(1).and_then(|a| a.to_str()) != Some("host") {
        return Ok(args);
    }
    let mut file = None;
    let mut rest: Vec<OsString> = Vec::new();
    let mut it = args.iter().skip(2);
    while let Some(a) = it.next() {
        match a.to_str() {
            Some("--config") => {
                let f = it
                    .next()
                    .ok_or_else(|| anyhow!("--config needs a file: --config host.toml"))?;
                file = Some(f.clone());
            }
            Some(s) if s.starts_with("--config=") => file = Some(s["--config=".len()..].into()),
            _ => rest.push(a.clone()),
        }
    }
    let Some(file) = file else {
        return Ok(args);
    };
    let path = Path::new(&file);
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the host's config file {}", path.display()))?;
    let given: Vec<String> = rest
        .iter()
        .filter_map(|a| a.to_str()?.strip_prefix("--"))
        .map(|a| a.split('=').next().unwrap_or(a).to_string())
        .collect();
    let flags = flags_of(&text, host).map_err(|e| anyhow!("{}:{e}", path.display()))?;
    let mut out: Vec<OsString> = args[..2].to_vec();
    for (long, values) in flags {
        if !given.contains(&long) {
            out.extend(values.into_iter().map(OsString::from));
        }
    }
    out.extend(rest);
    Ok(out)
}

/// The flags a config file's text stands for, each with its long name and
/// its words (`["--bind", "0.0.0.0:7878"]`), checked one by one against
/// `host`. An error starts with the line it is about (`12: …`).
fn flags_of(text: &str, host: &clap::Command) -> Result<Vec<(String, Vec<String>)>> {
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let line = e.span().map_or(0, |s| {
            text[..s.start.min(text.len())].lines().count().max(1)
        });
        anyhow!("{line}: {}", e.message())
    })?;
    let mut out = Vec::new();
    for (key, value) in &table {
        let line = line_of(text, key);
        let long = key.replace('_', "-");
        let arg = host
            .get_arguments()
            .find(|a| a.get_long() == Some(long.as_str()) && long != "config")
            .ok_or_else(|| {
                let mut keys: Vec<String> = host
                    .get_arguments()
                    .filter_map(|a| a.get_long())
                    .filter(|l| *l != "help")
                    .map(|l| l.replace('-', "_"))
                    .collect();
                keys.sort();
                anyhow!(
                    "{line}: unknown key '{key}': the keys are host's flags ({})",
                    keys.join(", ")
                )
            })?;
        let switch = matches!(arg.get_action(), ArgAction::SetTrue | ArgAction::SetFalse);
        let repeatable = matches!(arg.get_action(), ArgAction::Append);
        let flag = format!("--{long}");
        let words = match value {
            toml::Value::Boolean(b) if switch => {
                if *b {
                    vec![flag]
                } else {
                    Vec::new()
                }
            }
            _ if switch => bail!("{line}: '{key}' is a switch: write {key} = true (or false)"),
            toml::Value::Array(items) if repeatable => {
                let mut w = Vec::new();
                for item in items {
                    w.push(flag.clone());
                    w.push(scalar(item).ok_or_else(|| {
                        anyhow!("{line}: '{key}' takes a list of strings or numbers")
                    })?);
                }
                w
            }
            v => vec![
                flag,
                scalar(v).ok_or_else(|| {
                    anyhow!(
                        "{line}: '{key}' takes a string or a number, not {}",
                        v.type_str()
                    )
                })?,
            ],
        };
        // The flag on its own, so a refused value is told with its line
        // (flags that need others, `requires`, are checked with the rest).
        let mut alone = vec!["host".to_string()];
        alone.extend(words.iter().cloned());
        if let Err(e) = host.clone().try_get_matches_from(&alone) {
            use clap::error::ErrorKind;
            if !matches!(
                e.kind(),
                ErrorKind::MissingRequiredArgument | ErrorKind::DisplayHelp
            ) {
                let said = e.to_string();
                let first = said
                    .lines()
                    .next()
                    .unwrap_or_default()
                    .trim_start_matches("error: ");
                bail!("{line}: {key}: {first}");
            }
        }
        out.push((long, words));
    }
    Ok(out)
}

/// A string or number as a flag's word.
fn scalar(v: &toml::Value) -> Option<String> {
    match v {
        toml::Value::String(s) => Some(s.clone()),
        toml::Value::Integer(i) => Some(i.to_string()),
        toml::Value::Float(f) => Some(f.to_string()),
        _ => None,
    }
}

/// The line (1-based) where `key` is set in `text`, 0 if not found.
fn line_of(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| {
            let l = l.trim_start().trim_start_matches('"');
            l.strip_prefix(key)
                .is_some_and(|r| r.trim_start_matches('"').trim_start().starts_with('='))
        })
        .map_or(0, |i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in for `host`'s flags, of each kind the real one has.
    fn host() -> clap::Command {
        clap::Command::new("host")
            .arg(
                clap::Arg::new("bind")
                    .long("bind")
                    .default_value("127.0.0.1:7878"),
            )
            .arg(
                clap::Arg::new("capacity")
                    .long("capacity")
                    .value_parser(clap::value_parser!(usize)),
            )
            .arg(
                clap::Arg::new("allow-origin")
                    .long("allow-origin")
                    .action(ArgAction::Append),
            )
            .arg(
                clap::Arg::new("voice-full")
                    .long("voice-full")
                    .action(ArgAction::SetTrue),
            )
            .arg(clap::Arg::new("cluster").long("cluster"))
            .arg(clap::Arg::new("zone").long("zone").requires("cluster"))
    }

    fn words(v: &[&str]) -> Vec<OsString> {
        v.iter().map(OsString::from).collect()
    }

    fn file(text: &str) -> tempfile::NamedTempFile {
        let f = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(f.path(), text).unwrap();
        f
    }

    #[test]
    fn the_files_flags_come_first_and_the_command_line_wins() {
        let f = file(
            "bind = \"0.0.0.0:9000\"\ncapacity = 12\nallow_origin = [\"https://a\", \"https://b\"]\nvoice-full = true\nzone = \"hall\"\n",
        );
        let p = f.path().to_str().unwrap();
        let out = expand(
            words(&[
                "ls",
                "host",
                "--config",
                p,
                "--capacity",
                "3",
                "--allow-origin=https://c",
            ]),
            &host(),
        )
        .unwrap();
        assert_eq!(
            out,
            words(&[
                "ls",
                "host",
                "--bind",
                "0.0.0.0:9000",
                "--voice-full",
                "--zone",
                "hall",
                "--capacity",
                "3",
                "--allow-origin=https://c",
            ])
        );
        // Without --config, or for another command, nothing changes.
        let plain = words(&["ls", "host", "--bind", "1.2.3.4:5"]);
        assert_eq!(expand(plain.clone(), &host()).unwrap(), plain);
        let join = words(&["ls", "join", "--config", p]);
        assert_eq!(expand(join.clone(), &host()).unwrap(), join);
    }

    #[test]
    fn bad_keys_and_values_are_refused_with_their_line() {
        let cases = [
            (
                "bind = \"x:1\"\ncolour = \"red\"\n",
                "2: unknown key 'colour'",
            ),
            (
                "\n\ncapacity = \"many\"\n",
                "3: capacity: invalid value 'many'",
            ),
            ("voice_full = 1\n", "1: 'voice_full' is a switch"),
            (
                "capacity = [1, 2]\n",
                "1: 'capacity' takes a string or a number, not array",
            ),
            ("bind = \n", "1: "),
            ("config = \"other.toml\"\n", "1: unknown key 'config'"),
        ];
        for (text, want) in cases {
            let f = file(text);
            let p = f.path().to_str().unwrap().to_string();
            let e = expand(words(&["ls", "host", "--config", &p]), &host())
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(&format!("{p}:{want}")), "{text:?}: {e}");
        }
        let e = expand(words(&["ls", "host", "--config", "/no/such.toml"]), &host()).unwrap_err();
        assert!(format!("{e:#}").contains("/no/such.toml"), "{e:#}");
    }

    /// A value for every one of the real `host`'s flags, as a config file
    /// writes it and as the command line does.
    const EVERY_FLAG: &[(&str, &str, &[&str])] = &[
        ("bind", "\"0.0.0.0:9001\"", &["0.0.0.0:9001"]),
        ("token", "\"s3cret\"", &["s3cret"]),
        ("data", "\"memory\"", &["memory"]),
        ("world", "\"room.toml\"", &["room.toml"]),
        ("capacity", "40", &["40"]),
        ("max_message_bytes", "9000", &["9000"]),
        ("heartbeat_timeout", "7.5", &["7.5"]),
        ("pos_threshold", "0.1", &["0.1"]),
        ("deg_threshold", "5", &["5"]),
        ("heartbeat", "4", &["4"]),
        (
            "cluster",
            "\"nats://127.0.0.1:4222\"",
            &["nats://127.0.0.1:4222"],
        ),
        ("host_id", "\"h1\"", &["h1"]),
        ("zone", "\"hall\"", &["hall"]),
        ("cluster_timeout", "2.5", &["2.5"]),
        ("cluster_ack_timeout", "4", &["4"]),
        ("snapshot_every", "500", &["500"]),
        ("password", "\"pw\"", &["pw"]),
        ("resume_window", "12", &["12"]),
        ("max_connections", "300", &["300"]),
        ("max_per_address", "8", &["8"]),
        (
            "allow_origin",
            "[\"https://a\", \"https://b\"]",
            &["https://a", "https://b"],
        ),
        ("max_messages_per_s", "150", &["150"]),
        ("max_bytes_per_s", "100000", &["100000"]),
        ("max_strokes_per_min", "90", &["90"]),
        ("max_voice_per_s", "60", &["60"]),
        ("session_threads", "2", &["2"]),
        ("mixer_threads", "1", &["1"]),
        ("moderator_token", "\"m0d\"", &["m0d"]),
        ("admin_token", "\"adm1n\"", &["adm1n"]),
    ];

    #[test]
    fn every_host_flag_is_settable_from_the_file_as_on_the_command_line() {
        use clap::CommandFactory;
        let cli = crate::Cli::command();
        let host = cli.find_subcommand("host").unwrap();
        let longs: Vec<&str> = host
            .get_arguments()
            .filter_map(|a| a.get_long())
            .filter(|l| !["help", "config"].contains(l))
            .collect();
        for long in &longs {
            assert!(
                EVERY_FLAG
                    .iter()
                    .any(|(k, ..)| k.replace('_', "-") == *long),
                "--{long} has no case here: add it"
            );
        }
        let text: String = EVERY_FLAG
            .iter()
            .map(|(k, v, _)| format!("{k} = {v}\n"))
            .collect();
        let f = file(&text);
        let from_file = expand(
            words(&["ls", "host", "--config", f.path().to_str().unwrap()]),
            host,
        )
        .unwrap();
        let mut by_hand = words(&["ls", "host"]);
        for (k, _, vals) in EVERY_FLAG {
            for v in *vals {
                by_hand.push(format!("--{}", k.replace('_', "-")).into());
                by_hand.push(v.into());
            }
        }
        let (a, b) = (
            host.clone().try_get_matches_from(&from_file[1..]).unwrap(),
            host.clone().try_get_matches_from(&by_hand[1..]).unwrap(),
        );
        let mut set = 0;
        for arg in host.get_arguments() {
            let id = arg.get_id();
            let raw = |m: &clap::ArgMatches| -> Option<Vec<OsString>> {
                m.get_raw(id.as_str())
                    .map(|v| v.map(OsString::from).collect())
            };
            assert_eq!(raw(&a), raw(&b), "--{id}");
            if arg.get_long().is_some_and(|l| longs.contains(&l)) {
                set += 1;
                assert_eq!(
                    a.value_source(id.as_str()),
                    Some(clap::parser::ValueSource::CommandLine),
                    "--{id} was not set from the file"
                );
            }
        }
        assert_eq!(set, longs.len());
    }
}
