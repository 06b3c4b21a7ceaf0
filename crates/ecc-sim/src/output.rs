//! Output paths: decided before any work starts, written without destroying what is there.
//!
//! Every program and binding of the project (the `ecc-sim` commands, `ecc-controller --log`,
//! `ecc.write_mcap`, `ecc.simulate_to_file`) opens its output files through this module, so they
//! all follow one rule:
//!
//! | what the path names | what happens |
//! |---|---|
//! | nothing yet, or a regular file | written **atomically**: a hidden temporary file in the same directory (`.<name>.<random>.tmp`), synced and renamed over the path when complete; removed on any error, on a dropped [`OutputFile`] and therefore on every interrupt path |
//! | a character device or a FIFO | **written through**: opened for writing (no create, no truncation, no rename), so `/dev/null`, `/dev/full` or a pipe to a reader stay what they are; bytes already written cannot be taken back |
//! | a directory, a block device, a socket, a missing or non-directory parent, a place the process may not write | refused by [`OutputPath::check`] before any work, with the path and the reason |
//! | the same file as another output of the same run | refused by [`check_distinct`] before any work |
//!
//! A FIFO is opened when the writing starts ([`OutputPath::create`]); like any program writing
//! to a FIFO this waits for a reader. A write-through target is never truncated: a character
//! device has no length and a FIFO cannot be truncated, so truncation could only surprise.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Why an output path cannot be used or written. Each names the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The path does not end in a file name (`..`, `/`).
    #[error("invalid output path `{}`: it does not end in a file name", path.display())]
    NoFileName {
        /// The path.
        path: PathBuf,
    },
    /// The path cannot be written at all (decided before any work).
    #[error("cannot write `{}`: {reason}", path.display())]
    Refused {
        /// The path.
        path: PathBuf,
        /// Why, in words.
        reason: String,
        /// The closest I/O error kind (`IsADirectory`, `NotFound`, `PermissionDenied`, …), for
        /// bindings that map it to an exception type.
        kind: io::ErrorKind,
    },
    /// Two outputs of one run name the same file.
    #[error("`{}` is given for both {first} and {second}: each output needs its own file", path.display())]
    SameFile {
        /// The path (as given for the second output).
        path: PathBuf,
        /// What the first output is (`--out`).
        first: String,
        /// What the second output is (`--csv`).
        second: String,
    },
    /// Writing failed after the start.
    #[error("cannot {op} `{}`: {source}", path.display())]
    Io {
        /// What was being done.
        op: &'static str,
        /// The path.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
}

impl OutputError {
    /// The path concerned.
    pub fn path(&self) -> &Path {
        match self {
            OutputError::NoFileName { path }
            | OutputError::Refused { path, .. }
            | OutputError::SameFile { path, .. }
            | OutputError::Io { path, .. } => path,
        }
    }
}

/// How a checked output path is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// A new name or a regular file: a temporary file renamed over it when complete.
    Atomic,
    /// A character device or a FIFO: written in place, never replaced.
    WriteThrough,
}

/// Which file a path names, for telling two outputs apart.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    /// An existing file: device and inode.
    Existing(u64, u64),
    /// A new name: its canonical directory and the name.
    New(PathBuf, std::ffi::OsString),
}

/// An output path that passed [`OutputPath::check`].
#[derive(Debug, Clone)]
pub struct OutputPath {
    path: PathBuf,
    kind: OutputKind,
    identity: Identity,
}

fn refused(path: &Path, kind: io::ErrorKind, reason: impl Into<String>) -> OutputError {
    OutputError::Refused {
        path: path.to_path_buf(),
        reason: reason.into(),
        kind,
    }
}

fn refused_io(path: &Path, e: &io::Error) -> OutputError {
    refused(path, e.kind(), e.to_string())
}

/// The directory a file at `path` is created in.
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

#[cfg(unix)]
fn identity_of(m: &fs::Metadata) -> Identity {
    use std::os::unix::fs::MetadataExt;
    Identity::Existing(m.dev(), m.ino())
}

#[cfg(not(unix))]
fn identity_of(_m: &fs::Metadata) -> Identity {
    Identity::New(PathBuf::new(), Default::default())
}

/// What kind of existing non-regular file `ft` is, if it is one this module writes through or
/// refuses.
#[cfg(unix)]
fn special_kind(ft: &fs::FileType) -> Option<Result<OutputKind, &'static str>> {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_char_device() || ft.is_fifo() {
        Some(Ok(OutputKind::WriteThrough))
    } else if ft.is_block_device() {
        // Writing a log over a disk would destroy it.
        Some(Err("it is a block device (a disk); refusing to write over it"))
    } else if ft.is_socket() {
        Some(Err("it is a socket"))
    } else {
        None
    }
}

#[cfg(not(unix))]
fn special_kind(_ft: &fs::FileType) -> Option<Result<OutputKind, &'static str>> {
    None
}

impl OutputPath {
    /// Decides how `path` will be written, before any work: see the [module](self) table.
    ///
    /// A new name's directory must exist and accept a new file (probed with a temporary file
    /// that is removed at once); an existing regular file must be writable by this process (a
    /// read-only file says the user wants it kept, although a rename could replace it); a
    /// character device or FIFO must be writable. Nothing at `path` is changed.
    ///
    /// # Errors
    /// [`OutputError::Refused`] naming the path and the reason.
    pub fn check(path: &Path) -> Result<Self, OutputError> {
        let Some(name) = path.file_name() else {
            return Err(OutputError::NoFileName {
                path: path.to_path_buf(),
            });
        };
        // Symbolic links are followed: a link to a device writes through to the device, and a
        // link to a regular file has its target replaced ([`resolved`]), never the link.
        match fs::metadata(path) {
            Ok(m) => {
                let ft = m.file_type();
                if ft.is_dir() {
                    return Err(refused(
                        path,
                        io::ErrorKind::IsADirectory,
                        "it is a directory (an output file is never renamed over one)",
                    ));
                }
                if let Some(kind) = special_kind(&ft) {
                    let kind = kind.map_err(|r| refused(path, io::ErrorKind::InvalidInput, r))?;
                    // `access(W_OK)` without opening: opening a FIFO for writing blocks until a
                    // reader comes, which must not happen before the work starts.
                    check_access(path)?;
                    return Ok(Self {
                        path: path.to_path_buf(),
                        kind,
                        identity: identity_of(&m),
                    });
                }
                if let Err(e) = OpenOptions::new().append(true).open(path) {
                    return Err(refused_io(path, &e));
                }
                probe_dir(path, name)?;
                Ok(Self {
                    path: resolved(path),
                    kind: OutputKind::Atomic,
                    identity: identity_of(&m),
                })
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                if fs::symlink_metadata(path).is_ok() {
                    return Err(refused(
                        path,
                        io::ErrorKind::NotFound,
                        "it is a symbolic link to nothing",
                    ));
                }
                let dir = probe_dir(path, name)?;
                Ok(Self {
                    path: path.to_path_buf(),
                    kind: OutputKind::Atomic,
                    identity: Identity::New(dir, name.to_os_string()),
                })
            }
            Err(e) => Err(refused_io(path, &e)),
        }
    }

    /// The path as given (a symbolic link to a regular file resolved to its target, so that the
    /// rename replaces the file, not the link).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How it will be written.
    pub fn kind(&self) -> OutputKind {
        self.kind
    }

    /// Whether `self` and `other` name the same file.
    pub fn same_file(&self, other: &OutputPath) -> bool {
        self.identity == other.identity
    }

    /// Starts writing: a temporary file next to the path, or the device or FIFO itself (which
    /// may wait for a FIFO's reader).
    ///
    /// # Errors
    /// [`OutputError::Io`] when the file cannot be created or opened.
    pub fn create(&self) -> Result<OutputFile, OutputError> {
        self.create_interruptible(&mut || false)
    }

    /// [`create`](Self::create) that waits for a FIFO's reader in steps of 20 ms, asking
    /// `interrupted` between them, so that Ctrl-C ends the wait.
    ///
    /// # Errors
    /// [`OutputError::Io`] when the file cannot be created or opened, of kind `Interrupted`
    /// when `interrupted` said yes.
    pub fn create_interruptible(
        &self,
        interrupted: &mut dyn FnMut() -> bool,
    ) -> Result<OutputFile, OutputError> {
        let io_err = |op| {
            let path = self.path.clone();
            move |source| OutputError::Io { op, path, source }
        };
        let inner = match self.kind {
            OutputKind::Atomic => {
                let tmp = temp_file(&self.path).map_err(io_err("create a temporary file for"))?;
                Inner::Temp(BufWriter::with_capacity(1 << 16, tmp))
            }
            OutputKind::WriteThrough => {
                let f = open_through(&self.path, interrupted).map_err(io_err("open"))?;
                Inner::Through {
                    w: BufWriter::with_capacity(1 << 16, f),
                    pos: 0,
                }
            }
        };
        Ok(OutputFile {
            path: self.path.clone(),
            inner: Some(inner),
        })
    }

    /// Writes the whole file with `body` ([`create`](Self::create), `body`, then
    /// [`OutputFile::commit`]); on an error from `body` nothing replaces the path.
    ///
    /// # Errors
    /// [`OutputError`] from creating or committing; `body`'s error converted with `From`.
    pub fn write_with<E, F>(&self, body: F) -> Result<(), E>
    where
        E: From<OutputError>,
        F: FnOnce(&mut OutputFile) -> Result<(), E>,
    {
        let mut f = self.create()?;
        body(&mut f)?;
        f.commit()?;
        Ok(())
    }
}

/// Opens a device or FIFO for writing. A FIFO without a reader makes a non-blocking open fail
/// with `ENXIO`: retried every 20 ms until a reader comes or `interrupted` says stop; the file is
/// then switched back to blocking writes (a reader that is slow must slow the writer, not make
/// it fail).
#[cfg(unix)]
fn open_through(path: &Path, interrupted: &mut dyn FnMut() -> bool) -> io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    loop {
        match OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
        {
            Ok(f) => {
                let fd = f.as_raw_fd();
                // SAFETY: `fd` is open for the lifetime of `f`; F_GETFL/F_SETFL take no pointers.
                let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
                if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK) } < 0 {
                    return Err(io::Error::last_os_error());
                }
                return Ok(f);
            }
            Err(e) if e.raw_os_error() == Some(libc::ENXIO) => {
                if interrupted() {
                    return Err(io::Error::new(
                        io::ErrorKind::Interrupted,
                        "interrupted while waiting for the FIFO's reader",
                    ));
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Err(e) => return Err(e),
        }
    }
}

#[cfg(not(unix))]
fn open_through(path: &Path, _interrupted: &mut dyn FnMut() -> bool) -> io::Result<File> {
    OpenOptions::new().write(true).open(path)
}

/// The target of a symbolic link to an existing regular file, else `path`.
fn resolved(path: &Path) -> PathBuf {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()),
        _ => path.to_path_buf(),
    }
}

/// A new hidden temporary file `.<name>.<random>.tmp` in `path`'s directory, created with mode
/// 0666 less the umask (as a plain `File::create` would), not tempfile's private 0600: the
/// finished file is the user's.
fn temp_file(path: &Path) -> io::Result<tempfile::NamedTempFile> {
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(path.file_name().unwrap_or_default());
    prefix.push(".");
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(".tmp").rand_bytes(6);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(parent_dir(path))
}

/// Checks that `path`'s directory exists and accepts a new file; returns the directory,
/// canonical.
fn probe_dir(path: &Path, _name: &std::ffi::OsStr) -> Result<PathBuf, OutputError> {
    let dir = parent_dir(path);
    match fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(refused(
                path,
                io::ErrorKind::NotADirectory,
                format!("`{}` is not a directory", dir.display()),
            ))
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Err(refused(
                path,
                io::ErrorKind::NotFound,
                format!("directory `{}` does not exist", dir.display()),
            ))
        }
        Err(e) => {
            return Err(refused(
                path,
                e.kind(),
                format!("directory `{}`: {e}", dir.display()),
            ))
        }
    }
    // Removed when dropped, at once.
    temp_file(path).map_err(|e| {
        refused(
            path,
            e.kind(),
            format!("directory `{}` does not accept a new file: {e}", dir.display()),
        )
    })?;
    Ok(fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf()))
}

#[cfg(unix)]
fn check_access(path: &Path) -> Result<(), OutputError> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|_| refused(path, io::ErrorKind::InvalidInput, "it contains a NUL byte"))?;
    // SAFETY: `c` is a valid NUL-terminated string for the duration of the call.
    if unsafe { libc::access(c.as_ptr(), libc::W_OK) } != 0 {
        return Err(refused_io(path, &io::Error::last_os_error()));
    }
    Ok(())
}

#[cfg(not(unix))]
fn check_access(_path: &Path) -> Result<(), OutputError> {
    Ok(())
}

/// Refuses outputs of one run that name the same file, before any work. `outputs` pairs each
/// checked path with what it is (`--out`, `--csv`).
///
/// # Errors
/// [`OutputError::SameFile`] for the first pair found.
pub fn check_distinct(outputs: &[(&OutputPath, &str)]) -> Result<(), OutputError> {
    for (i, (a, what_a)) in outputs.iter().enumerate() {
        for (b, what_b) in &outputs[i + 1..] {
            if a.same_file(b) {
                return Err(OutputError::SameFile {
                    path: b.path.clone(),
                    first: (*what_a).to_string(),
                    second: (*what_b).to_string(),
                });
            }
        }
    }
    Ok(())
}

enum Inner {
    Temp(BufWriter<tempfile::NamedTempFile>),
    /// A device or FIFO; `pos` counts the bytes written so that `Seek` can answer "where am I"
    /// (all a non-seeking MCAP writer asks).
    Through {
        w: BufWriter<File>,
        pos: u64,
    },
}

/// An output being written ([`OutputPath::create`]). Dropped without [`commit`](Self::commit)
/// (an error, an interrupt, a panic), a temporary file is removed and the path is untouched.
pub struct OutputFile {
    path: PathBuf,
    inner: Option<Inner>,
}

impl OutputFile {
    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether this output can seek (a temporary file); a device or FIFO cannot (MCAP writers
    /// then buffer each chunk instead of seeking back).
    pub fn is_seekable(&self) -> bool {
        matches!(self.inner, Some(Inner::Temp(_)))
    }

    /// Whether this writes through to a device or FIFO.
    pub fn is_write_through(&self) -> bool {
        matches!(self.inner, Some(Inner::Through { .. }))
    }

    /// Flushes and, for a temporary file, syncs it and renames it over the path.
    ///
    /// # Errors
    /// [`OutputError::Io`] naming the path; the temporary file is removed then.
    pub fn commit(mut self) -> Result<(), OutputError> {
        let path = self.path.clone();
        let io_err = |op| {
            let path = path.clone();
            move |source| OutputError::Io { op, path, source }
        };
        match self.inner.take() {
            Some(Inner::Temp(w)) => {
                let tmp = w.into_inner().map_err(|e| io_err("write")(e.into_error()))?;
                tmp.as_file().sync_all().map_err(io_err("sync"))?;
                tmp.persist(&path)
                    .map_err(|e| io_err("rename the temporary file to")(e.error))?;
                Ok(())
            }
            Some(Inner::Through { mut w, .. }) => w.flush().map_err(io_err("write")),
            None => Ok(()),
        }
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self.inner.as_mut() {
            Some(Inner::Temp(w)) => w.write(buf),
            Some(Inner::Through { w, pos }) => {
                let n = w.write(buf)?;
                *pos += n as u64;
                Ok(n)
            }
            None => Err(io::Error::other("output already committed")),
        }
    }
    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        match self.inner.as_mut() {
            Some(Inner::Temp(w)) => w.write_all(buf),
            Some(Inner::Through { w, pos }) => {
                w.write_all(buf)?;
                *pos += buf.len() as u64;
                Ok(())
            }
            None => Err(io::Error::other("output already committed")),
        }
    }
    fn flush(&mut self) -> io::Result<()> {
        match self.inner.as_mut() {
            Some(Inner::Temp(w)) => w.flush(),
            Some(Inner::Through { w, .. }) => w.flush(),
            None => Ok(()),
        }
    }
}

impl Seek for OutputFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        match self.inner.as_mut() {
            Some(Inner::Temp(w)) => w.seek(to),
            Some(Inner::Through { pos, .. }) => match to {
                // The only seek a non-seeking writer makes: asking for the position.
                SeekFrom::Current(0) => Ok(*pos),
                SeekFrom::Start(p) if p == *pos => Ok(*pos),
                _ => Err(io::Error::new(
                    io::ErrorKind::Unsupported,
                    "a device or FIFO cannot seek",
                )),
            },
            None => Err(io::Error::other("output already committed")),
        }
    }
}
