//! Streams a long session to a null sink (memory does not grow with its
//! length): `cargo run --release -p gazecal-simulator --example long_session -- meeting4 3600`.

use gazecal_simulator::{simulate, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scenario: Scenario = args.next().unwrap_or_else(|| "meeting4".into()).parse()?;
    let duration: f64 = args.next().unwrap_or_else(|| "3600".into()).parse()?;
    let summary = simulate(scenario, 1, Some(duration), &mut |_| Ok::<(), std::io::Error>(()))?;
    println!("{summary:?}");
    Ok(())
}
