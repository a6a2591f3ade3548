//! Reads a session recording, for profiling the reader (`perf record`, or
//! instruction counts under `valgrind --tool=callgrind`, which are
//! repeatable on a loaded machine): `read_recording FILE [--ahead N]` counts
//! the records (reading N lines ahead, in parallel; default line by line),
//! `read_recording FILE --adapter` runs `gazecal eval`'s reading step
//! (`collect_recording`: reader and session adapter).

use gazecal_eval::data::collect_recording;
use gazecal_eval::EvalConfig;
use gazecal_recording::RecordingReader;

fn count(path: &str, ahead: usize) -> Result<String, String> {
    let reader = RecordingReader::open(path)
        .map_err(|e| e.to_string())?
        .parse_ahead(ahead);
    let mut count = 0u64;
    for record in reader {
        record.map_err(|e| e.to_string())?;
        count += 1;
    }
    Ok(format!("{count} records"))
}

fn adapt(path: &str) -> Result<String, String> {
    let defaults = EvalConfig::default();
    let users =
        collect_recording(path.as_ref(), defaults.fps, defaults.labels, 0).map_err(|e| e.to_string())?;
    let labels: usize = users.iter().map(|u| u.weak.len()).sum();
    Ok(format!("{} users, {labels} weak labels", users.len()))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let option = |name: &str| args.iter().position(|a| a == name).map(|i| args.get(i + 1));
    let ahead = match option("--ahead") {
        None => Some(0),
        Some(value) => value.and_then(|v| v.parse().ok()),
    };
    let path = args.first().filter(|a| !a.starts_with("--"));
    let (Some(path), Some(ahead)) = (path, ahead) else {
        eprintln!("usage: read_recording FILE [--ahead N | --adapter]");
        std::process::exit(2);
    };
    let outcome = if args.iter().any(|a| a == "--adapter") {
        adapt(path)
    } else {
        count(path, ahead)
    };
    match outcome {
        Ok(what) => println!("{path}: {what}"),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
