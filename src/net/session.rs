//! zenoh peer sessions for [`super::Link`]: the server listens, every robot connects to it.
//!
//! The configuration keeps everything on the endpoints given: multicast scouting (which by
//! default announces on 224.0.0.224:7446) and gossip are off, a robot listens nowhere,
//! and the defaults are loopback addresses. A zenoh JSON5 configuration file (`--zenoh-config`)
//! goes under these: what it sets wins (TLS endpoints and certificates, access control,
//! even scouting), our defaults fill in only where it is silent, and endpoints named on
//! the command line win over both. Key expressions carry the world hash, so two
//! runs on one machine never hear each other. Only zenoh's synchronous `Wait` API is used.

use std::path::Path;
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

/// Our safe defaults: a peer that listens on `listen` and connects to `connect` only, no
/// multicast scouting, no gossip, and quick connection retries. Applied where a user's
/// configuration file is silent.
pub fn safe_defaults(listen: &[String], connect: &[String]) -> Vec<(&'static str, String)> {
    let list = |v: &[String]| serde_json::Value::from(v.to_vec()).to_string();
    vec![
        ("mode", r#""peer""#.to_string()),
        ("listen/endpoints", list(listen)),
        ("connect/endpoints", list(connect)),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
        // a robot started before its server retries soon, not after zenoh's default second
        (
            "connect/retry",
            "{ period_init_ms: 20, period_max_ms: 500, period_increase_factor: 2 }".to_string(),
        ),
    ]
}

/// Whether the JSON5 document `doc` sets the `/`-separated `key`.
fn sets(doc: &serde_json::Value, key: &str) -> bool {
    key.split('/').try_fold(doc, |v, k| v.get(k)).is_some()
}

/// A zenoh configuration: the JSON5 file `file` (TLS, access control, anything zenoh
/// reads) if given, then `defaults` wherever the file is silent, then `set` (endpoints the
/// command line names) over both.
pub fn config(
    file: Option<&Path>,
    defaults: &[(&str, String)],
    set: &[(&str, String)],
) -> Result<zenoh::Config, NetError> {
    let (mut c, doc) = match file {
        None => (zenoh::Config::default(), serde_json::Value::Null),
        Some(f) => {
            let at = |e: &dyn std::fmt::Display| NetError::Config {
                file: f.display().to_string(),
                message: e.to_string(),
            };
            let text = std::fs::read_to_string(f).map_err(|e| at(&e))?;
            let doc: serde_json::Value = json5::from_str(&text).map_err(|e| at(&e))?;
            if !doc.is_object() {
                return Err(at(&"not a JSON5 object"));
            }
            (zenoh::Config::from_json5(&text).map_err(|e| at(&e))?, doc)
        }
    };
    for (k, v) in defaults {
        if !sets(&doc, k) {
            c.insert_json5(k, v).map_err(zerr)?;
        }
    }
    for (k, v) in set {
        c.insert_json5(k, v).map_err(zerr)?;
    }
    Ok(c)
}

/// An endpoint list as JSON5 (for [`config`]'s `set`).
pub fn endpoints(v: &[&str]) -> String {
    serde_json::Value::from(v.iter().map(|s| s.to_string()).collect::<Vec<_>>()).to_string()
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

    /// The server of run `world`, listening on `listen` (else where the configuration
    /// file says, else [`DEFAULT_ENDPOINT`]).
    pub fn server(listen: Option<&str>, world: u64, file: Option<&Path>) -> Result<Self, NetError> {
        let p = prefix(world);
        let set: Vec<_> = listen
            .map(|l| ("listen/endpoints", endpoints(&[l])))
            .into_iter()
            .collect();
        Self::open(
            config(file, &safe_defaults(&[DEFAULT_ENDPOINT.into()], &[]), &set)?,
            format!("{p}/server"),
            format!("{p}/robot/*"),
        )
    }

    /// Robot `id` of run `world`, connecting to the server at `connect` (else where the
    /// configuration file says, else [`DEFAULT_ENDPOINT`]).
    pub fn robot(
        connect: Option<&str>,
        world: u64,
        id: usize,
        file: Option<&Path>,
    ) -> Result<Self, NetError> {
        let p = prefix(world);
        let set: Vec<_> = connect
            .map(|l| ("connect/endpoints", endpoints(&[l])))
            .into_iter()
            .collect();
        Self::open(
            config(file, &safe_defaults(&[], &[DEFAULT_ENDPOINT.into()]), &set)?,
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

    fn get(c: &zenoh::Config, k: &str) -> String {
        c.get_json(k).unwrap().replace(' ', "")
    }

    #[test]
    fn config_stays_on_the_given_endpoints() {
        let c = config(
            None,
            &safe_defaults(&[], &[DEFAULT_ENDPOINT.to_string()]),
            &[],
        )
        .unwrap();
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
        assert_eq!(get(&c, "scouting/gossip/enabled"), "false");
        assert_eq!(get(&c, "listen/endpoints"), "[]");
        assert_eq!(get(&c, "connect/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
    }

    #[test]
    fn config_file_wins_where_it_speaks_and_defaults_fill_the_rest() {
        let dir = std::env::temp_dir().join(format!("dmbd-zcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("z.json5");
        // a JSON5 file: comments, unquoted keys; multicast on, ACL on, its own listen list
        std::fs::write(
            &f,
            r#"{ // ours
              scouting: { multicast: { enabled: true } },
              listen: { endpoints: ["tcp/127.0.0.1:9999"] },
              access_control: { enabled: true, default_permission: "deny" },
            }"#,
        )
        .unwrap();
        let d = safe_defaults(&[DEFAULT_ENDPOINT.to_string()], &[]);
        let c = config(Some(&f), &d, &[]).unwrap();
        assert_eq!(get(&c, "scouting/multicast/enabled"), "true");
        assert_eq!(get(&c, "scouting/gossip/enabled"), "false");
        assert_eq!(get(&c, "listen/endpoints"), r#"["tcp/127.0.0.1:9999"]"#);
        assert_eq!(get(&c, "access_control/enabled"), "true");
        assert_eq!(get(&c, "mode"), r#""peer""#);
        // the command line over both
        let set = [("listen/endpoints", endpoints(&["tcp/127.0.0.1:1234"]))];
        let c = config(Some(&f), &d, &set).unwrap();
        assert_eq!(get(&c, "listen/endpoints"), r#"["tcp/127.0.0.1:1234"]"#);
        // a bad file names itself
        std::fs::write(&f, "{ scouting: ").unwrap();
        let e = config(Some(&f), &d, &[]).unwrap_err().to_string();
        assert!(e.contains("z.json5"), "{e}");
        let e = config(Some(&dir.join("missing.json5")), &d, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.json5"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
