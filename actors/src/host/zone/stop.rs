//! How the zone stops: a shutdown tells every member here and the other
//! hosts; a drain moves the members here to the zone's other hosts (held
//! away meanwhile, so nobody hears they left); the close releases the
//! store. Handlers only; the zone's own state is in `zone`.

use actix::prelude::*;
use net::Closing;

use crate::cluster::bus::BusEvent;
use crate::host::zone::Zone;
use crate::host::zone::messages::{Close, Drain, Shutdown};

impl Handler<Shutdown> for Zone {
    type Result = usize;

    fn handle(&mut self, msg: Shutdown, _ctx: &mut Self::Context) -> usize {
        self.closing = true;
        let notice = Closing { reason: msg.reason };
        for out in self.locals() {
            out.close(notice.clone());
        }
        self.say(BusEvent::Bye);
        self.locals().count()
    }
}

impl Handler<Drain> for Zone {
    type Result = usize;

    fn handle(&mut self, msg: Drain, _ctx: &mut Self::Context) -> usize {
        self.draining = true;
        let mut moved = 0;
        for out in self.locals() {
            out.move_away(msg.reason.clone());
            moved += 1;
        }
        tracing::info!(moved, "drained: members sent to the zone's other hosts");
        moved
    }
}

impl Handler<Close> for Zone {
    type Result = ();

    fn handle(&mut self, _msg: Close, ctx: &mut Self::Context) {
        self.closing = true;
        self.store = None;
        ctx.stop();
    }
}
