//! Prints each AGV's published pose, wheel speeds and status about once a second: a quick look at a
//! running mesh (`cargo run -p transhumus-sim --example watch -- 127.0.0.1 1338`).

use std::time::{Duration, Instant};

use transhumus_bus::{Bus, BusOptions, Endpoints};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let main = args.next().unwrap_or_else(|| "127.0.0.1".into());
    let pub_port = args.next().map(|p| p.parse()).transpose()?.unwrap_or(1338);
    let seconds: u64 = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(u64::MAX);
    let endpoints = Endpoints {
        main,
        pub_port,
        ..Endpoints::default()
    };
    let subscriber = Bus::new(endpoints, BusOptions::default()).subscriber()?;
    let end = Instant::now() + Duration::from_secs(seconds.min(1 << 30));
    let mut last = Instant::now() - Duration::from_secs(1);
    while Instant::now() < end {
        let Some(snapshot) = subscriber.recv(Duration::from_millis(200))? else {
            continue;
        };
        if last.elapsed() < Duration::from_secs(1) {
            continue;
        }
        last = Instant::now();
        for (host, s) in &snapshot.agvs {
            println!(
                "{host}: x {:7.2} y {:7.2} a {:5.2}  vm {:?}  nt {:?}  inside {}  {}",
                s.x,
                s.y,
                s.a,
                s.vm.map(|v| v.round()),
                s.nt,
                s.inside,
                s.status
            );
        }
    }
    Ok(())
}
