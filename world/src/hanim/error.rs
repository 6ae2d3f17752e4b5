//! What can go wrong loading an avatar file, typed, with the line where it
//! makes sense and the fix in words.

/// Why a file could not be loaded as an H-Anim avatar.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    #[error("cannot read {path}: {message}")]
    Io { path: String, message: String },
    #[error(
        "the file is {bytes} bytes, over the {limit}-byte limit for avatar files (decompressed); \
         an H-Anim avatar is usually under 1 MiB: drop animations or textures"
    )]
    TooLarge { bytes: u64, limit: u64 },
    #[error("the file is empty")]
    Empty,
    #[error(
        "the file is binary, not text (byte {offset} is 0x{byte:02x}): expected VRML97 (.wrl), \
         gzip-compressed VRML (.wrz, .wrl.gz), X3D XML (.x3d), or a VRM / glTF binary (.vrm, .glb, \
         starting \"glTF\")"
    )]
    NotText { offset: usize, byte: u8 },
    #[error(
        "not an avatar file: it starts with {start:?}; expected a VRML97 file (first line \
         \"#VRML V2.0 utf8\"), gzip-compressed VRML, X3D XML (\"<?xml\" or \"<X3D\"), or VRM / \
         glTF (a GLB, or glTF JSON with an \"asset\")"
    )]
    UnknownFormat { start: String },
    #[error("{what} is not supported: {fix}")]
    Unsupported { what: String, fix: String },
    #[error("the glTF file cannot be read: {message}")]
    Gltf { message: String },
    #[error(
        "the glTF file's buffer {uri:?} is outside the file: an avatar must carry its data inside \
         (a .glb or .vrm, or data: URIs); pack it as one .glb"
    )]
    GltfExternal { uri: String },
    #[error(
        "not a humanoid: {lacking}; a VRM avatar or a skinned glTF whose skeleton has hips, two \
         legs, a spine, two arms and a head is needed"
    )]
    NotHumanoid { lacking: String },
    #[error("the gzip data is corrupt or truncated: {message}")]
    Gzip { message: String },
    #[error("the file is truncated: it ends at line {line} inside {open}")]
    Truncated { line: u32, open: String },
    #[error("syntax error at line {line}: {message}")]
    Syntax { line: u32, message: String },
    #[error("XML error at line {line}: {message}")]
    Xml { line: u32, message: String },
    #[error(
        "USE {name} at line {line} refers to a node that contains it (a cycle); DEF/USE must form a tree"
    )]
    CyclicUse { name: String, line: u32 },
    #[error("USE {name} at line {line} names no earlier DEF")]
    UndefinedUse { name: String, line: u32 },
    #[error("nesting deeper than {limit} levels at line {line}; a humanoid needs far fewer")]
    TooDeep { line: u32, limit: usize },
    #[error(
        "no H-Anim humanoid in this {format} file: looked for a Humanoid node (VRML97 PROTO \
         instance) or an HAnimHumanoid element (X3D)"
    )]
    NoHumanoid { format: String },
    #[error("the humanoid {name:?} (line {line}) has no joints: add a skeleton of Joint nodes")]
    NoJoints { name: String, line: u32 },
    #[error("the humanoid has more than {limit} joints and sites; that is not a human skeleton")]
    TooManyJoints { limit: usize },
    #[error("bad value for {field} at line {line}: {message}")]
    BadValue {
        field: String,
        line: u32,
        message: String,
    },
    #[error(
        "the avatar's standing height comes out at {height_m:.3} m, outside {min_m}–{max_m} m: \
         {hint}"
    )]
    ImplausibleSize {
        height_m: f32,
        min_m: f32,
        max_m: f32,
        hint: String,
    },
}
