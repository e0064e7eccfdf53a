//! The shipped configuration files parse and agree with the embedded defaults.

use rsi_proto::protocol::{DEFAULT_ETHERNET_CONFIG_XML, EthernetConfig};
use rsi_server::settings::ServeSettings;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The config with the force/torque sensor (on-line compensation) is shipped as embedded.
#[test]
fn force_sensor_controller_file_is_the_embedded_one() {
    let path = format!("{ROOT}/config/kuka/RSI_EthernetConfig_fts.xml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text,
        rsi_proto::protocol::FTS_ETHERNET_CONFIG_XML,
        "config/kuka/ and the embedded config with the sensor differ"
    );
    let c = EthernetConfig::load(&path).unwrap();
    for tag in ["AIPos.A1", "AIPos.A6", "FTS.Fx", "FTS.Mz", "RIst.X"] {
        assert!(c.send_layout().slot(tag).is_some(), "{tag}");
    }
}

#[test]
fn controller_file_is_the_embedded_default() {
    let path = format!("{ROOT}/config/kuka/RSI_EthernetConfig.xml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text, DEFAULT_ETHERNET_CONFIG_XML,
        "config/kuka/ and the embedded default differ"
    );
    let c = EthernetConfig::load(&path).unwrap();
    assert_eq!(c.sentype(), "ImFree");
    assert_eq!(c.port(), 49152);
    for tag in ["RIst.X", "RSol.C", "AIPos.A6", "ASPos.A1", "Delay.D"] {
        assert!(c.send_layout().slot(tag).is_some(), "{tag}");
    }
    for a in ["X", "Y", "Z", "A", "B", "C"] {
        assert!(c.receive_layout().slot(&format!("RKorr.{a}")).is_some());
    }
}

#[test]
fn server_file_parses_to_the_defaults() {
    let s = ServeSettings::load(std::path::Path::new(&format!(
        "{ROOT}/config/rsi-server.toml"
    )))
    .unwrap();
    assert_eq!(
        s,
        ServeSettings::default(),
        "the commented file shows the defaults"
    );
}

#[test]
fn bad_settings_name_the_key() {
    let e = ServeSettings::from_toml_str("controller = \"robot\"\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("s.toml") && e.contains("controller"), "{e}");
    let e = ServeSettings::from_toml_str("[envelope]\nramp_in = 3\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("s.toml") && e.contains("ramp_in"), "{e}");
    let e = ServeSettings::from_toml_str("listen = 5\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("listen") && e.contains("line 1"), "{e}");
}

/// The example systemd unit: its ExecStart is a valid `fsw-rsi serve` command line, it stops
/// with SIGTERM (which ramps out) and leaves the server more than the ramp-out plus one second
/// of the shipped settings before SIGKILL.
#[test]
fn the_systemd_unit_runs_serve_and_leaves_time_for_the_ramp_out() {
    let text = std::fs::read_to_string(format!("{ROOT}/config/fsw-rsi.service")).unwrap();
    let value = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("{key}=")))
            .unwrap_or_else(|| panic!("no {key}= in the unit"))
            .trim()
            .to_string()
    };
    assert_eq!(value("KillSignal"), "SIGTERM");
    let exec = value("ExecStart");
    let mut words = exec.split_whitespace();
    assert!(words.next().unwrap().ends_with("/fsw-rsi"));
    let args: Vec<&str> = words.collect();
    assert_eq!(args.first(), Some(&"serve"), "{exec}");
    // clap checks every option before printing the help: unknown options fail.
    let out = std::process::Command::new(crate::support::BIN)
        .args(&args)
        .arg("--help")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{exec}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let settings = ServeSettings::load(std::path::Path::new(&format!(
        "{ROOT}/config/rsi-server.toml"
    )))
    .unwrap();
    let grace_s = 0.012 * f64::from(settings.envelope.ramp_out_cycles) + 1.0;
    let stop_s: f64 = value("TimeoutStopSec").parse().unwrap();
    assert!(stop_s > grace_s, "TimeoutStopSec {stop_s} s <= {grace_s} s");
}
