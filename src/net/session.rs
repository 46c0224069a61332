//! zenoh peer sessions for [`super::Link`]: the server listens, every robot connects to it.
//!
//! The configuration keeps everything on the endpoints given: multicast scouting (which by
//! default announces on 224.0.0.224:7446) and gossip are off, a robot listens nowhere,
//! and the defaults are loopback addresses. Key expressions carry the world hash, so two
//! runs on one machine never hear each other. Only zenoh's synchronous `Wait` API is used.

use std::time::Duration;

use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use super::{Link, NetError};

/// The server's default endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

fn zerr(e: impl std::fmt::Display) -> NetError {
    NetError::Zenoh(e.to_string())
}

/// A peer configuration that listens on `listen` and connects to `connect` only.
pub fn config(listen: &[String], connect: &[String]) -> Result<zenoh::Config, NetError> {
    let list = |v: &[String]| serde_json::to_string(v).map_err(zerr);
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""peer""#).map_err(zerr)?;
    c.insert_json5("listen/endpoints", &list(listen)?)
        .map_err(zerr)?;
    c.insert_json5("connect/endpoints", &list(connect)?)
        .map_err(zerr)?;
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(zerr)?;
    c.insert_json5("scouting/gossip/enabled", "false")
        .map_err(zerr)?;
    // a robot started before its server retries soon, not after zenoh's default second
    c.insert_json5(
        "connect/retry",
        r#"{ period_init_ms: 20, period_max_ms: 500, period_increase_factor: 2 }"#,
    )
    .map_err(zerr)?;
    Ok(c)
}

/// One side's zenoh session, publisher and subscriber.
pub struct ZenohLink {
    // field order = drop order: undeclare before the session closes
    publisher: Publisher<'static>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    session: zenoh::Session,
}

fn prefix(world: u64) -> String {
    format!("dmbd/{world:016x}")
}

impl ZenohLink {
    fn open(config: zenoh::Config, publish: String, subscribe: String) -> Result<Self, NetError> {
        let session = zenoh::open(config).wait().map_err(zerr)?;
        let subscriber = session.declare_subscriber(subscribe).wait().map_err(zerr)?;
        let publisher = session
            .declare_publisher(publish)
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(zerr)?;
        Ok(ZenohLink {
            publisher,
            subscriber,
            session,
        })
    }

    /// The server of run `world`, listening on `listen`.
    pub fn server(listen: &str, world: u64) -> Result<Self, NetError> {
        let p = prefix(world);
        Self::open(
            config(&[listen.to_string()], &[])?,
            format!("{p}/server"),
            format!("{p}/robot/*"),
        )
    }

    /// Robot `id` of run `world`, connecting to the server at `connect`.
    pub fn robot(connect: &str, world: u64, id: usize) -> Result<Self, NetError> {
        let p = prefix(world);
        Self::open(
            config(&[], &[connect.to_string()])?,
            format!("{p}/robot/{id}"),
            format!("{p}/server"),
        )
    }

    /// Close the session (flushing what was sent).
    pub fn close(self) -> Result<(), NetError> {
        let ZenohLink {
            publisher,
            subscriber,
            session,
        } = self;
        drop(publisher);
        drop(subscriber);
        session.close().wait().map_err(zerr)
    }
}

impl Link for ZenohLink {
    fn send(&mut self, bytes: Vec<u8>) -> Result<(), NetError> {
        self.publisher.put(bytes).wait().map_err(zerr)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, NetError> {
        match self.subscriber.recv_timeout(timeout) {
            Ok(Some(s)) => Ok(Some(s.payload().to_bytes().into_owned())),
            Ok(None) => Ok(None),
            Err(_) => Err(NetError::Closed),
        }
    }
}

/// A free TCP port on 127.0.0.1 (bound and released; a tiny race remains).
pub fn free_port() -> Result<u16, NetError> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(zerr)?;
    l.local_addr().map(|a| a.port()).map_err(zerr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_stays_on_the_given_endpoints() {
        let c = config(&[], &[DEFAULT_ENDPOINT.to_string()]).unwrap();
        let get = |k: &str| c.get_json(k).unwrap().replace(' ', "");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("scouting/gossip/enabled"), "false");
        assert_eq!(get("listen/endpoints"), "[]");
        assert_eq!(get("connect/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
    }
}
