//! Opening input and output files, with transparent gzip.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter};
use std::path::Path;

use flate2::read::MultiGzDecoder;

/// The two bytes every gzip stream starts with.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// A buffered line source, boxed so that plain and gzip files share one type.
pub type Source = Box<dyn BufRead + Send>;

/// Opens `path` for reading; decompresses when the file starts with the gzip
/// magic bytes (whatever its extension, so a mis-named file still reads).
pub fn open_source(path: &Path) -> io::Result<Source> {
    let mut reader = BufReader::new(File::open(path)?);
    let gzip = reader.fill_buf()?.starts_with(&GZIP_MAGIC);
    if gzip {
        Ok(Box::new(BufReader::new(MultiGzDecoder::new(reader))))
    } else {
        Ok(Box::new(reader))
    }
}

/// Whether an output path asks for gzip compression (ends with `.gz`).
pub fn wants_gzip(path: &Path) -> bool {
    path.extension().is_some_and(|ext| ext.eq_ignore_ascii_case("gz"))
}

/// Creates (truncates) `path` for buffered writing.
pub fn create_sink(path: &Path) -> io::Result<BufWriter<File>> {
    Ok(BufWriter::new(File::create(path)?))
}

/// The name used for `path` in error messages: the path as given.
pub fn display_name(path: &Path) -> String {
    path.display().to_string()
}

/// Reads one line (without its `\n`) into `buf`; `Ok(false)` at end of input.
pub fn read_line(source: &mut impl BufRead, buf: &mut Vec<u8>) -> io::Result<bool> {
    buf.clear();
    if source.read_until(b'\n', buf)? == 0 {
        return Ok(false);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
    }
    Ok(true)
}
