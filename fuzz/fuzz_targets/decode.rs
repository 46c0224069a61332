//! Fuzz the wire protocol: arbitrary bytes must never panic or over-allocate the decoder
//! or either side's checker, and whatever decodes must encode back to the same bytes (the
//! encoding is canonical, so nothing a peer sends is silently reinterpreted).
#![no_main]

use dmbd::net::protocol::{Checker, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode(data) {
        assert_eq!(encode(&m), data, "decode ∘ encode is not the identity");
    }
    // a run of world 7, horizon 5, two robots of 10 controls, 2 denoising steps; the
    // server in every round, the robot (id 1) needing every round
    let mut server = Checker::new(7, 5, vec![10, 10], 2);
    let mut robot = Checker::new(7, 5, vec![10, 10], 2);
    robot.me = Some(1);
    for round in 0..=2 {
        let before = server.rejected.total();
        let ok = server.robot_message(data, round).is_some();
        assert_eq!(server.rejected.total(), before + u64::from(!ok));
        let before = robot.rejected.total();
        let ok = robot.server_message(data, round).is_some();
        assert_eq!(robot.rejected.total(), before + u64::from(!ok));
    }
});
