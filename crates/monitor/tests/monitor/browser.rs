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
