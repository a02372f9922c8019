//! Writes a synthetic flight log (see `updraft_flight_recorder::synthetic`) to try the
//! log tools without the simulator:
//! `cargo run -p updraft-flight-recorder --example synthetic_log -- out.mcap [seconds]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().unwrap_or_else(|| "synthetic.mcap".into());
    let seconds: f64 = args.next().map_or(Ok(200.0), |s| s.parse())?;
    let run = updraft_flight_recorder::synthetic::synthetic_run(seconds, 1);
    let file = std::io::BufWriter::new(std::fs::File::create(&path)?);
    let (_, losses) = run.record(file)?;
    println!("wrote {path}: {} messages", losses.total().written);
    Ok(())
}
