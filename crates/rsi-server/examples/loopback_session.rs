//! The server crate in a few lines: build the session core from the settings (the paper's
//! plan, the embedded RSI_EthernetConfig.xml), serve it on a loopback port, play a controller
//! for 300 cycles (a 12 ms IPOC step, RIst.X moving along the seam), print what came back, and
//! stop with a ramp-out.
//!
//! ```sh
//! cargo run -p rsi-server --example loopback_session
//! ```

use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use rsi_proto::Root;
use rsi_server::server::{RealtimeOptions, Server, ServerOptions};
use rsi_server::settings::ServeSettings;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // What `fsw-rsi serve` does with no configuration file.
    let settings = ServeSettings::default();
    let session = settings.load_session()?;
    let ethernet = session.ethernet.clone();
    let options = ServerOptions {
        listen: "127.0.0.1:0".parse()?,
        realtime: RealtimeOptions {
            fifo_priority: 0,
            lock_memory: false,
            cpu: None,
        },
        ..settings.server_options()
    };
    let server = Server::bind(session.core, options)?;
    let addr = server.local_addr()?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::spawn(move || server.run(&flag, |_, _, _, _| {}));
    println!("serving the paper's plan on {addr}");

    // The controller: the embedded config's SEND layout, written with the same codec.
    let controller = UdpSocket::bind("127.0.0.1:0")?;
    controller.set_read_timeout(Some(Duration::from_secs(1)))?;
    let rob = ethernet.send_layout();
    let sen = ethernet.receive_layout();
    let mut values = rob.new_values();
    values.fill_missing_with_zero();
    let mut reply = sen.new_values();
    let x = rob.slot("RIst.X").ok_or("no RIst.X")?;
    let z = sen.slot("RKorr.Z").ok_or("no RKorr.Z")?;
    let (mut out, mut buf) = (Vec::new(), [0u8; 65536]);
    let send_cycle = |k: u64,
                      values: &mut rsi_proto::protocol::Values,
                      out: &mut Vec<u8>|
     -> Result<(), Box<dyn std::error::Error>> {
        values.set(x, 1522.5 - 0.05 * k as f64)?;
        rob.write(Root::Rob, "KUKA", values, 1_000_000 + 12 * k, out, 4)?;
        controller.send_to(out, addr)?;
        Ok(())
    };
    for k in 0..300u64 {
        send_cycle(k, &mut values, &mut out)?;
        let (n, _) = controller.recv_from(&mut buf)?;
        let t = sen.parse(&buf[..n], Root::Sen, &mut reply)?;
        if k % 50 == 0 || k == 299 {
            let phase = if k < 250 { "ramping in" } else { "the plan's" };
            println!(
                "cycle {k:3}: IPOC {} RKorr.Z {:8.4} mm ({phase})",
                t.ipoc,
                reply.get(z).unwrap_or(f64::NAN)
            );
        }
    }
    // Stop: the server ramps the correction out to zero over 250 cycles while the controller
    // keeps sending, then returns its summary.
    stop.store(true, Ordering::Relaxed);
    let mut k = 300;
    while !thread.is_finished() {
        send_cycle(k, &mut values, &mut out)?;
        if controller.recv_from(&mut buf).is_err() {
            break;
        }
        k += 1;
    }
    let summary = thread.join().map_err(|_| "the server panicked")??;
    println!("{summary}");
    Ok(())
}
