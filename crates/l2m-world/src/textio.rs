//! The world's JSON files on disk, plain or gzip, with one rule for scenes
//! and episodes alike: a file is read as gzip when it starts with gzip's
//! magic bytes (whatever its name) and as UTF-8 text otherwise; it is
//! written gzip-compressed when its name ends in `.gz` (any case), through
//! `l2m_core::fsio` (atomic), with its parent folders created.

use std::io::{Read, Write};
use std::path::Path;

use l2m_core::fsio::{WriteError, write_atomic};

/// Where JSON text failed to parse: the field path (`rooms[2].kind`) and
/// the parser's message.
#[derive(Debug)]
pub struct JsonError {
    /// The path of the field that failed, `.` for the document.
    pub field: String,
    /// What the parser said.
    pub message: String,
}

/// Parses JSON text into `T`, naming the field that failed.
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, JsonError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| JsonError {
        field: e.path().to_string(),
        message: e.inner().to_string(),
    })
}

/// The text of `path` (see the module docs). Bytes that are not UTF-8
/// are an `InvalidData` error, as a failed decompression is.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    let bytes = std::fs::read(path)?;
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(bytes.as_slice()).read_to_string(&mut s)?;
        Ok(s)
    } else {
        String::from_utf8(bytes).map_err(|e| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("not UTF-8 text: {e}"),
            )
        })
    }
}

/// True if `path` names a gzip file (`.gz`, any case).
pub fn is_gz(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// Writes `text` to `path` atomically (see the module docs).
pub fn write_text(path: &Path, text: &str) -> Result<(), WriteError> {
    let io = |action, source| WriteError {
        path: path.to_path_buf(),
        action,
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| io("creating its folder", e))?;
    }
    if is_gz(path) {
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(text.as_bytes())
            .map_err(|e| io("compressing", e))?;
        let bytes = enc.finish().map_err(|e| io("compressing", e))?;
        write_atomic(path, &bytes)
    } else {
        write_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gzip_is_read_by_its_magic_bytes_and_written_by_its_name() {
        let d = std::env::temp_dir().join(format!("l2m-world-textio-{}", std::process::id()));
        let gz = d.join("sub/a.json.GZ");
        write_text(&gz, "{\"a\": 1}").unwrap();
        assert!(std::fs::read(&gz).unwrap().starts_with(&[0x1f, 0x8b]));
        // A gzip file under a plain name still reads.
        let plain_name = d.join("b.json");
        std::fs::copy(&gz, &plain_name).unwrap();
        assert_eq!(read_text(&plain_name).unwrap(), "{\"a\": 1}");
        write_text(&plain_name, "x").unwrap();
        assert_eq!(std::fs::read(&plain_name).unwrap(), b"x");
        std::fs::write(&plain_name, [0xff, 0xfe]).unwrap();
        let e = read_text(&plain_name).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("not UTF-8"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
