//! The `tracing` subscriber every gazecal process logs through, iceoryx2's
//! own messages included (iceoryx2 is built with its `tracing` logger).
//!
//! iceoryx2 puts into each message's `origin` field the `Debug` form of the
//! object that logs it — for a failed connection between two ports that is
//! the whole port, several kilobytes on one line, which buries the message.
//! This subscriber keeps every field but cuts `origin` to
//! [`ORIGIN_MAX_CHARS`], saying how much it left out. (Feature `log`.)

use std::fmt::{self, Write as _};
use tracing::field::Field;
use tracing_subscriber::field::MakeExt;
use tracing_subscriber::fmt::format::{debug_fn, Writer};
use tracing_subscriber::EnvFilter;

/// The most characters of an `origin` field printed.
pub const ORIGIN_MAX_CHARS: usize = 160;

/// Installs the subscriber for this process: lines on stderr, filtered by
/// `filter` (callers build it from `RUST_LOG` or their `--log` option). A
/// second call keeps the first subscriber (e.g. in tests).
pub fn init(filter: EnvFilter) {
    init_with_writer(filter, std::io::stderr);
}

/// [`init`], writing lines to what `writer` makes (tests capture them).
pub fn init_with_writer<W>(filter: EnvFilter, writer: W)
where
    W: for<'w> tracing_subscriber::fmt::MakeWriter<'w> + Send + Sync + 'static,
{
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .fmt_fields(
            debug_fn(
                |w: &mut Writer<'_>, field: &Field, value: &dyn fmt::Debug| match field.name() {
                    "message" => write!(w, "{value:?}"),
                    "origin" => {
                        let mut text = String::new();
                        write!(text, "{value:?}")?;
                        write!(w, "origin={}", shortened(&text, ORIGIN_MAX_CHARS))
                    }
                    name => write!(w, "{name}={value:?}"),
                },
            )
            .delimited(" "),
        )
        .try_init();
}

/// `text` if it has at most `max` characters, else its first `max` and a
/// note of how many were left out.
fn shortened(text: &str, max: usize) -> std::borrow::Cow<'_, str> {
    match text.char_indices().nth(max) {
        None => text.into(),
        Some((end, _)) => {
            let left_out = text[end..].chars().count();
            format!("{}… ({left_out} more characters)", &text[..end]).into()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_long_text_is_shortened_and_the_cut_is_said() {
        assert_eq!(shortened("abc", 3), "abc");
        assert_eq!(shortened("abcd", 3), "abc… (1 more characters)");
        // Characters, not bytes: never a cut inside a UTF-8 sequence.
        assert_eq!(shortened("ééé", 2), "éé… (1 more characters)");
    }

    /// A shared buffer the subscriber writes its lines to.
    #[derive(Clone, Default)]
    struct Lines(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

    impl std::io::Write for Lines {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0
                .lock()
                .map_err(|_| std::io::ErrorKind::Other)?
                .extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn an_iceoryx2_origin_dump_is_cut_and_everything_else_kept() {
        let lines = Lines::default();
        let sink = lines.clone();
        init_with_writer(EnvFilter::new("info"), move || sink.clone());
        // What iceoryx2's `tracing` logger emits: `origin` is the `Debug`
        // of the object that logs (iceoryx2-bb-loggers, `Logger::log`).
        let dump = format!(
            "Publisher {{ {} }}",
            "connection: Connection { .. }, ".repeat(200)
        );
        tracing::warn!(
            target: "iceoryx2_bb_loggers",
            origin = format_args!("{dump}"),
            "Unable to establish connection to new subscriber."
        );
        tracing::info!(user = "p1", samples = 3, "ours, untouched");
        let text = String::from_utf8(lines.0.lock().unwrap().clone()).unwrap();
        let out: Vec<&str> = text.lines().collect();
        assert_eq!(out.len(), 2, "{text}");
        assert!(
            out[0].contains("Unable to establish connection to new subscriber."),
            "{}",
            out[0]
        );
        let left_out = dump.chars().count() - ORIGIN_MAX_CHARS;
        assert!(
            out[0].contains(&format!(
                "origin={}… ({left_out} more characters)",
                &dump[..ORIGIN_MAX_CHARS]
            )),
            "{}",
            out[0]
        );
        assert!(out[0].len() < ORIGIN_MAX_CHARS + 300, "{} bytes", out[0].len());
        assert!(
            out[1].ends_with("ours, untouched user=\"p1\" samples=3"),
            "{}",
            out[1]
        );
    }
}
