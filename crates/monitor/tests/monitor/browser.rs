//! The status page in a real headless browser (Debian's chromium): its script runs, follows
//! the live stream, and the values on the page change while the producer runs.
//!
//! With `FSW_MONITOR_SCREENSHOT=PATH` the test also writes a screenshot of the page there
//! (docs/monitor.png is made so).

use monitor::MonitorOptions;

use crate::server::Running;
use test_support::cdp::Chromium;

/// Pixels of the live points' blue (#1570ef) on a correction plot.
const BLUE_PIXELS: &str = "(() => { const c = document.getElementById('corr-y'); \
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0; \
    for (let i = 0; i < d.length; i += 4) \
      if (d[i] < 60 && d[i+1] > 90 && d[i+1] < 140 && d[i+2] > 200 && d[i+3] > 200) n++; \
    return n; })()";

#[test]
fn the_page_loads_in_headless_chromium_and_its_live_values_change() {
    if !test_support::require_tools(
        "the_page_loads_in_headless_chromium_and_its_live_values_change",
        &["chromium"],
        "apt-get install -y chromium",
    ) {
        return;
    }
    let mut run = Running::start(MonitorOptions::default());
    run.wait_for_records(5);
    let url = format!("http://{}/", run.addr);
    let mut page = Chromium::launch(&url, 1400, 1250);
    page.assert_monitor_values_change();
    // The plan loaded and the plots are drawn with live points.
    assert_eq!(
        page.eval("state.plan.axes.join(',')"),
        serde_json::json!("y,z,b")
    );
    page.wait_for(&format!("{BLUE_PIXELS} > 20"), "live points drawn");
    let state = page.eval("document.getElementById('state').textContent");
    assert!(
        state == "correcting" || state == "ramping in",
        "state on the page: {state}"
    );
    let sha = page.eval("document.querySelector('#files td.sha').textContent");
    assert_eq!(sha, serde_json::json!(run.plan_sha256));
    if let Ok(path) = std::env::var("FSW_MONITOR_SCREENSHOT") {
        // Most of a pass of the path (2500 cycles), so that the plots show the live points
        // along the plan.
        run.wait_for_records(2000);
        let png = page.screenshot();
        assert!(png.starts_with(b"\x89PNG"));
        std::fs::write(&path, png).expect("write the screenshot");
        eprintln!("screenshot written to {path}");
    }
    drop(page);
    let report = run.stop_producer();
    assert_eq!(report.allocations, 0, "the producer allocated");
}

/// With joint corrections (AK) the page labels the six plots A1..A6 in degrees and does not draw
/// the plan's Cartesian curves behind them.
#[test]
fn with_joint_corrections_the_page_labels_joints_and_drops_the_cartesian_plan() {
    if !test_support::require_tools(
        "with_joint_corrections_the_page_labels_joints_and_drops_the_cartesian_plan",
        &["chromium"],
        "apt-get install -y chromium",
    ) {
        return;
    }
    let mut run = Running::start_with(MonitorOptions::default(), rsi_proto::CorrectionSpace::Joint);
    run.wait_for_records(5);
    let url = format!("http://{}/", run.addr);
    let mut page = Chromium::launch(&url, 1000, 900);
    page.wait_for(
        "typeof state !== 'undefined' && state.joint === true",
        "the status read",
    );
    assert_eq!(page.eval("state.plan"), serde_json::Value::Null);
    let titles = page.eval(
        "Array.from(document.querySelectorAll('#corr .panel .t')).map(t => t.textContent).join('|')",
    );
    let titles = titles.as_str().unwrap_or_default().to_owned();
    assert!(
        titles.starts_with("A1 deg, joint correction (AK)") && titles.contains("|A6 "),
        "{titles}"
    );
    page.wait_for(&format!("{BLUE_PIXELS} > 20"), "live points drawn");
    drop(page);
    let _ = run.stop_producer();
}
