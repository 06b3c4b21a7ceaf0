//! Writing logs to files by the rule of [`crate::output`]: atomically over a new name or a
//! regular file, through to a device or FIFO, never over a directory.

use super::error::LogError;
use super::logger::{series_is_consistent, LogMeta, LogOptions, McapLogger};
use crate::output::{OutputFile, OutputPath};
use crate::record::SimResult;
use ecc_core::model::compass::CompassModel;
use std::path::Path;

/// Writes `result` to `path` as MCAP with [`LogOptions::default`] (see [`write_result_with`]).
///
/// # Errors
/// As [`write_result_with`].
pub fn write_result(
    path: &Path,
    meta: &LogMeta,
    model: &CompassModel,
    result: &SimResult,
) -> Result<(), LogError> {
    write_result_with(path, meta, model, result, &LogOptions::default())
}

/// Writes `result` to `path` as MCAP ([`McapLogger::log_result`]), never leaving a half-written
/// file nor replacing anything but a regular file ([`crate::output`]): a new name or a regular
/// file gets a hidden temporary file in the same directory, flushed, synced and renamed over
/// `path` on success and removed on any error; a character device or FIFO is written through.
///
/// # Errors
/// [`LogError::InvalidPath`] when `path` has no file name; [`LogError::InvalidInput`] for a
/// time series whose columns differ in length; [`LogError::Io`] (with the path) when the path is
/// refused (a directory, a missing directory, …) or the file cannot be created, written or
/// renamed; [`LogError::Mcap`] when the MCAP writer fails.
pub fn write_result_with(
    path: &Path,
    meta: &LogMeta,
    model: &CompassModel,
    result: &SimResult,
    opts: &LogOptions,
) -> Result<(), LogError> {
    if !series_is_consistent(&result.series) {
        return Err(LogError::InvalidInput("time-series columns differ in length"));
    }
    let out = OutputPath::check(path)?;
    write_log(&out, meta, Some(model), *opts, |log| log.log_result(result))
}

/// Writes one MCAP log to a checked output: opens it ([`OutputPath::create`]), hands `body` a
/// logger on it, finishes the log and commits the file. On an error (or a panic, or an
/// interrupt that makes `body` return an error) a temporary file is removed and the path is
/// untouched; a device or FIFO keeps what was written.
///
/// # Errors
/// `body`'s error, or [`LogError`] from opening, finishing or committing (with the path).
pub fn write_log<T>(
    out: &OutputPath,
    meta: &LogMeta,
    model: Option<&CompassModel>,
    opts: LogOptions,
    body: impl FnOnce(&mut McapLogger<OutputFile>) -> Result<T, LogError>,
) -> Result<T, LogError> {
    let path = out.path();
    let file = out.create()?;
    let mut log = McapLogger::on_output(file, meta, model, opts).map_err(|e| e.with_path(path))?;
    let value = body(&mut log).map_err(|e| e.with_path(path))?;
    let file = log.finish().map_err(|e| e.with_path(path))?;
    file.commit()?;
    Ok(value)
}
