//! Small text-file parsing shared by the readers: numbers with the file and line in errors.

use crate::error::DataError;
use nalgebra::Matrix4;
use std::path::Path;

/// The whole file as text, bounded like every metadata file (a link to `/dev/zero` or a FIFO
/// is refused, not read forever); errors name it.
pub(crate) fn read_text(path: &Path) -> Result<String, DataError> {
    crate::formats::read_text_bounded(path, crate::formats::MAX_TEXT_FILE_BYTES)
        .map_err(|e| DataError::io(path, e))
}

/// The count a COLMAP header comment states, e.g. 2 of `# Number of images: 2, mean
/// observations per image: 0` for `what` = `images`; `None` when no comment says.
pub(crate) fn stated_count(text: &str, what: &str) -> Option<usize> {
    let key = format!("Number of {what}:");
    text.lines()
        .map(str::trim_start)
        .filter(|line| line.starts_with('#'))
        .find_map(|line| {
            let after = &line[line.find(&key)? + key.len()..];
            let digits: String = after
                .trim_start()
                .chars()
                .take_while(char::is_ascii_digit)
                .collect();
            digits.parse().ok()
        })
}

/// Parses one number; the error names the file, the line (1-based) and the token.
pub(crate) fn number(path: &Path, line: usize, token: &str) -> Result<f64, DataError> {
    token
        .parse::<f64>()
        .map_err(|_| DataError::invalid(path, format!("line {line}: {token:?} is not a number")))
}

/// Every whitespace-separated number of a file.
pub(crate) fn numbers(path: &Path) -> Result<Vec<f64>, DataError> {
    let text = read_text(path)?;
    let mut values = Vec::new();
    for (i, line) in text.lines().enumerate() {
        for token in line.split_whitespace() {
            values.push(number(path, i + 1, token)?);
        }
    }
    Ok(values)
}

/// A 4×4 matrix of 16 numbers in row-major order (non-finite entries are kept: callers
/// decide what they mean).
pub(crate) fn matrix4(path: &Path) -> Result<Matrix4<f64>, DataError> {
    let values = numbers(path)?;
    if values.len() != 16 {
        return Err(DataError::invalid(
            path,
            format!(
                "expected a 4x4 matrix (16 numbers), found {} numbers",
                values.len()
            ),
        ));
    }
    Ok(Matrix4::from_row_slice(&values))
}
