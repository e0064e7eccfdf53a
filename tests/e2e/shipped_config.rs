//! The shipped configuration files parse and agree with the embedded defaults.

use rsi_proto::protocol::{DEFAULT_ETHERNET_CONFIG_XML, EthernetConfig};
use rsi_server::settings::ServeSettings;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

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
