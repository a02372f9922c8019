//! The one way Updraft creates an output file and reads an input file.
//!
//! Output: [`create_new`] never overwrites unless asked (`--force`), never follows a
//! symlink at the target and creates with `O_CREAT | O_EXCL` semantics, so a file
//! that appears between the check and the write is not clobbered either. With
//! `force` only a regular file or a symlink (the link itself, not what it points to)
//! is replaced; a directory, device or pipe never is.
//!
//! Input: [`read_to_string_limited`] reads at most a given number of bytes and names
//! the limit beyond it, so `/dev/zero` or an endless pipe is an error, not a process
//! that grows until the kernel kills it.

use std::fs::{File, OpenOptions};
use std::io::Read;
use std::path::Path;

/// Longest line of an error message about an input, bytes: a longer one (a key, a value
/// or a line quoted from a huge input) is cut, with its length said.
pub const MAX_ERROR_LINE_BYTES: usize = 240;

/// Most lines of an error message about an input (a multi-line value quoted in it).
pub const MAX_ERROR_LINES: usize = 12;

/// `m` with each line cut to [`MAX_ERROR_LINE_BYTES`] and at most [`MAX_ERROR_LINES`]
/// lines: an error that quotes its input stays short.
pub fn clip_message(m: &str) -> String {
    if m.len() <= MAX_ERROR_LINE_BYTES && !m.contains('\n') {
        return m.to_string();
    }
    let lines = m.split('\n').count();
    let mut out = String::new();
    for (i, line) in m.split('\n').enumerate() {
        if i == MAX_ERROR_LINES {
            out.push_str(&format!("\n… ({} more lines)", lines - i));
            break;
        }
        if i > 0 {
            out.push('\n');
        }
        if line.len() > MAX_ERROR_LINE_BYTES {
            let cut = (0..=MAX_ERROR_LINE_BYTES)
                .rev()
                .find(|&i| line.is_char_boundary(i))
                .unwrap_or(0);
            out.push_str(&format!(
                "{}… (a line of {} bytes)",
                &line[..cut],
                line.len()
            ));
        } else {
            out.push_str(line);
        }
    }
    out
}

/// Largest text input (scenario TOML, CSV on stdin, …) read whole, bytes (64 MiB).
pub const MAX_TEXT_INPUT_BYTES: u64 = 64 << 20;

/// Creates `path` for writing, new (see the module docs for `force`). The error names
/// the path and what to do.
pub fn create_new(path: &Path, force: bool) -> Result<File, String> {
    let shown = path.display();
    match std::fs::symlink_metadata(path) {
        Ok(m) => {
            let t = m.file_type();
            if !force {
                let what = if t.is_symlink() {
                    "exists (a symlink)"
                } else if t.is_dir() {
                    "exists (a directory)"
                } else {
                    "exists"
                };
                return Err(format!(
                    "{shown} {what}; pass --force to replace it, or choose another name"
                ));
            }
            if !(t.is_file() || t.is_symlink()) {
                return Err(format!(
                    "{shown} exists and is not a regular file; not replaced even with --force"
                ));
            }
            std::fs::remove_file(path).map_err(|e| format!("cannot replace {shown}: {e}"))?;
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(format!("cannot check {shown}: {e}")),
    }
    // `create_new` is O_CREAT | O_EXCL: it fails on any existing entry, a symlink
    // (even a dangling one) included, and so never writes through one.
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => {
                format!("{shown} appeared while it was being created; pass --force to replace it")
            }
            _ => format!("cannot create {shown}: {e}"),
        })
}

/// Reads at most `limit` bytes of `reader` as UTF-8 (`what` names it in errors).
pub fn read_to_string_limited(reader: impl Read, limit: u64, what: &str) -> Result<String, String> {
    let mut buf = Vec::new();
    reader
        .take(limit.saturating_add(1))
        .read_to_end(&mut buf)
        .map_err(|e| format!("cannot read {what}: {e}"))?;
    if buf.len() as u64 > limit {
        return Err(format!(
            "{what} is larger than {} MiB (the input limit); is it the right file?",
            limit >> 20
        ));
    }
    String::from_utf8(buf).map_err(|e| format!("{what} is not UTF-8 text: {e}"))
}

/// Reads the file at `path` with [`read_to_string_limited`].
pub fn read_file_limited(path: &Path, limit: u64) -> Result<String, String> {
    let f = File::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    read_to_string_limited(f, limit, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("updraft-files-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_existing_file_is_kept_without_force_and_replaced_with_it() {
        let d = dir("force");
        let p = d.join("a.txt");
        std::fs::write(&p, "old").unwrap();
        let e = create_new(&p, false).unwrap_err();
        assert!(e.contains("--force"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        create_new(&p, true).unwrap().write_all(b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_symlink_at_the_target_is_never_written_through() {
        let d = dir("link");
        let victim = d.join("victim");
        std::fs::write(&victim, "keep").unwrap();
        let link = d.join("out");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        assert!(create_new(&link, false).unwrap_err().contains("symlink"));
        create_new(&link, true).unwrap().write_all(b"x").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        assert!(std::fs::symlink_metadata(&link).unwrap().is_file());
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_directory_or_device_is_not_replaced_even_with_force() {
        let d = dir("dev");
        assert!(
            create_new(&d, true)
                .unwrap_err()
                .contains("not a regular file")
        );
        assert!(
            create_new(Path::new("/dev/null"), true)
                .unwrap_err()
                .contains("not a regular file")
        );
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn endless_input_stops_at_the_limit_with_a_named_error() {
        let e = read_to_string_limited(std::io::repeat(b'a'), 1 << 20, "stdin").unwrap_err();
        assert!(e.contains("stdin") && e.contains("1 MiB"), "{e}");
        let ok = read_to_string_limited(&b"abc"[..], 3, "x").unwrap();
        assert_eq!(ok, "abc");
        assert!(read_to_string_limited(&[0xffu8][..], 3, "x").is_err());
    }
}
