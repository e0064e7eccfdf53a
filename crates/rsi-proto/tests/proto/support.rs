//! What the session, clock and hostile-input tests share: the paper's plan and the default
//! config's telegram.

use std::sync::OnceLock;

use rsi_proto::protocol::{EthernetConfig, Root};

/// The paper's compensated plan, built once per test binary.
pub fn paper_plan() -> &'static plan::Plan {
    static P: OnceLock<plan::Plan> = OnceLock::new();
    P.get_or_init(plan::paper_plan)
}

/// A `<Rob>` telegram of the default config: RIst X = `x` (mm), Delay `delay`, the other values
/// zero.
pub fn telegram(ipoc: u64, x: f64, delay: u64) -> Vec<u8> {
    let config = EthernetConfig::default_imfree();
    let layout = config.send_layout();
    let mut v = layout.new_values();
    v.fill_missing_with_zero();
    v.set(layout.slot("RIst.X").unwrap(), x).unwrap();
    v.set(layout.slot("Delay.D").unwrap(), delay as f64)
        .unwrap();
    let mut out = Vec::new();
    layout
        .write(Root::Rob, "KUKA", &v, ipoc, &mut out, 4)
        .unwrap();
    out
}
