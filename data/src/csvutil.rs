//! Streaming CSV helpers shared by the readers: columns by name, fields with line numbers.

use std::fs::File;
use std::io::BufReader;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::DataError;

/// Largest position or extent a reader accepts, in the file's unit (m or ft): beyond any
/// local or projected road coordinate, far below where f32 differences overflow.
pub(crate) const MAX_COORDINATE: f32 = 1.0e7;
/// Largest vehicle length or width, in the file's unit.
pub(crate) const MAX_SIZE: f32 = 1000.0;
/// Vehicle and recording ids: what a u32 holds.
pub(crate) const ID_RANGE: RangeInclusive<i64> = 0..=u32::MAX as i64;
/// Lane ids of any road a reader knows (highD counts markings of both carriageways).
pub(crate) const LANE_RANGE: RangeInclusive<i64> = -1000..=1000;

/// A CSV file read row by row; columns are looked up by name once.
pub(crate) struct CsvFile {
    path: PathBuf,
    reader: csv::Reader<BufReader<File>>,
    headers: Vec<String>,
    record: csv::StringRecord,
    line: u64,
}

impl CsvFile {
    pub(crate) fn open(path: &Path) -> Result<Self, DataError> {
        let file = File::open(path).map_err(|e| DataError::io(path, e))?;
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(false)
            .from_reader(BufReader::with_capacity(1 << 20, file));
        let headers = reader
            .headers()
            .map_err(|e| csv_error(path, &[], e))?
            .iter()
            .map(|h| h.trim_start_matches('\u{feff}').to_ascii_lowercase())
            .collect();
        Ok(Self { path: path.to_path_buf(), reader, headers, record: csv::StringRecord::new(), line: 1 })
    }

    /// Index of a required column (names match case-insensitively).
    pub(crate) fn column(&self, name: &str) -> Result<usize, DataError> {
        self.optional_column(name)
            .ok_or_else(|| DataError::MissingColumn { path: self.path.clone(), column: name.to_string() })
    }

    pub(crate) fn optional_column(&self, name: &str) -> Option<usize> {
        let name = name.to_ascii_lowercase();
        self.headers.iter().position(|h| *h == name)
    }

    /// Advances to the next row; `false` at the end of the file.
    pub(crate) fn next_row(&mut self) -> Result<bool, DataError> {
        match self.reader.read_record(&mut self.record) {
            Ok(more) => {
                self.line = self.record.position().map_or(self.line + 1, |p| p.line());
                Ok(more)
            }
            Err(e) => Err(csv_error(&self.path, &self.headers, e)),
        }
    }

    pub(crate) fn str(&self, index: usize) -> &str {
        self.record.get(index).unwrap_or("")
    }

    /// Parses field `index` of the current row; `what` names it in the error.
    pub(crate) fn parse<T: FromStr>(&self, index: usize, what: &str) -> Result<T, DataError> {
        let raw = self.str(index);
        raw.parse().map_err(|_| self.malformed(format!("{what}: cannot parse `{raw}`")))
    }

    /// Parses a real-valued field; NaN and infinities are errors (they would poison training).
    pub(crate) fn number(&self, index: usize, what: &str) -> Result<f32, DataError> {
        let v: f32 = self.parse(index, what)?;
        if !v.is_finite() {
            return Err(self.malformed(format!("{what}: not a finite number: `{}`", self.str(index))));
        }
        Ok(v)
    }

    /// Parses an integer column that some files write as a float (`12.0`).
    pub(crate) fn parse_int(&self, index: usize, what: &str) -> Result<i64, DataError> {
        let raw = self.str(index);
        if let Ok(v) = raw.parse::<i64>() {
            return Ok(v);
        }
        match raw.parse::<f64>() {
            Ok(v) if v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(v as i64),
            _ => Err(self.malformed(format!("{what}: not an integer: `{raw}`"))),
        }
    }

    /// Parses an integer field that must lie in `range` (ids, lanes, directions): a value
    /// outside it is an error, never a silent wrap into a narrower type.
    pub(crate) fn int_in(
        &self,
        index: usize,
        what: &str,
        range: RangeInclusive<i64>,
    ) -> Result<i64, DataError> {
        let v = self.parse_int(index, what)?;
        if !range.contains(&v) {
            return Err(self.malformed(format!(
                "{what}: {v} is outside {} to {}",
                range.start(),
                range.end()
            )));
        }
        Ok(v)
    }

    /// A position or extent in the file's unit: finite and within [`MAX_COORDINATE`], so that
    /// differences and velocities stay finite in f32.
    pub(crate) fn coordinate(&self, index: usize, what: &str) -> Result<f32, DataError> {
        let v = self.number(index, what)?;
        if v.abs() > MAX_COORDINATE {
            return Err(self.malformed(format!("{what}: {v} is beyond +-{MAX_COORDINATE:e}")));
        }
        Ok(v)
    }

    /// A vehicle's length or width in the file's unit: positive and at most [`MAX_SIZE`].
    pub(crate) fn size(&self, index: usize, what: &str) -> Result<f32, DataError> {
        let v = self.number(index, what)?;
        if !(v > 0.0 && v <= MAX_SIZE) {
            return Err(
                self.malformed(format!("{what}: {v} is not a vehicle size (above 0, at most {MAX_SIZE})"))
            );
        }
        Ok(v)
    }

    pub(crate) fn malformed(&self, message: String) -> DataError {
        DataError::Malformed { path: self.path.clone(), line: self.line, message }
    }
}

fn csv_error(path: &Path, headers: &[String], e: csv::Error) -> DataError {
    let line = e.position().map_or(0, |p| p.line());
    let message = match e.kind() {
        csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
            format!("{len} fields where the header has {expected_len}")
        }
        csv::ErrorKind::Utf8 { err, .. } => {
            let field = headers
                .get(err.field())
                .map_or_else(|| format!("field {}", err.field() + 1), |h| format!("`{h}`"));
            format!("{field} is not valid UTF-8")
        }
        _ => {
            let message = e.to_string();
            return match e.into_kind() {
                csv::ErrorKind::Io(io) => DataError::io(path, io),
                _ => DataError::Malformed { path: path.to_path_buf(), line, message },
            };
        }
    };
    DataError::Malformed { path: path.to_path_buf(), line, message }
}
