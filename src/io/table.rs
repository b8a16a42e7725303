//! CSV tables with a header line; columns are found by name, never by position.
//!
//! A table is read whole (tables here are profiles and summaries, not image data).
//! Cells are trimmed; a line starting with `#` is a comment. Numeric columns are
//! parsed as `f64`; a cell that does not parse is an error naming the file, the line
//! and the column — never a silent NaN. An empty cell is allowed only where the caller
//! asks for an optional column ([`Table::column_opt_f64`]).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A CSV table held in memory: the header and the rows as strings.
#[derive(Debug, Clone)]
pub struct Table {
    /// Where the table came from (used in error messages).
    pub path: PathBuf,
    /// Column names, trimmed.
    pub headers: Vec<String>,
    /// Rows of trimmed cells; each row has `headers.len()` cells.
    pub rows: Vec<Vec<String>>,
    /// 1-based line number in the file of each row (for messages).
    pub lines: Vec<usize>,
}

impl Table {
    /// Read a CSV file with a header line.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parse CSV text; `path` names the source in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let mut headers: Option<Vec<String>> = None;
        let mut rows = Vec::new();
        let mut lines = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|e| Error::format(path, format!("not valid CSV: {e}")))?;
            let line = record.position().map_or(0, |p| p.line() as usize);
            if record.iter().all(|c| c.is_empty()) {
                continue;
            }
            match &headers {
                None => {
                    let h: Vec<String> = record.iter().map(str::to_owned).collect();
                    if let Some(dup) = h
                        .iter()
                        .enumerate()
                        .find(|(i, c)| h[..*i].contains(c))
                        .map(|(_, c)| c)
                    {
                        return Err(Error::format(
                            path,
                            format!("column `{dup}` appears twice in the header"),
                        ));
                    }
                    headers = Some(h);
                }
                Some(h) => {
                    if record.len() != h.len() {
                        return Err(Error::format(
                            path,
                            format!(
                                "line {line}: {} cells but the header has {} columns",
                                record.len(),
                                h.len()
                            ),
                        ));
                    }
                    rows.push(record.iter().map(str::to_owned).collect());
                    lines.push(line);
                }
            }
        }
        let headers = headers.ok_or_else(|| {
            Error::format(
                path,
                "the file is empty: expected a header line and data rows",
            )
        })?;
        Ok(Table {
            path: path.to_owned(),
            headers,
            rows,
            lines,
        })
    }

    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True when the table has a header but no data rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Index of a column by name, or an error listing the columns present.
    pub fn column_index(&self, name: &str) -> Result<usize> {
        self.headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::MissingColumn {
                path: self.path.clone(),
                column: name.to_owned(),
                found: self.headers.join(","),
            })
    }

    /// The string cells of a column.
    pub fn column_str(&self, name: &str) -> Result<Vec<&str>> {
        let j = self.column_index(name)?;
        Ok(self.rows.iter().map(|r| r[j].as_str()).collect())
    }

    /// A numeric column; every cell must hold a finite number.
    pub fn column_f64(&self, name: &str) -> Result<Vec<f64>> {
        self.column_opt_f64(name)?
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                v.ok_or_else(|| {
                    Error::format(
                        &self.path,
                        format!("line {}: column `{name}` is empty", self.lines[i]),
                    )
                })
            })
            .collect()
    }

    /// A numeric column whose cells may be empty (`None`); a non-empty cell must hold
    /// a finite number.
    pub fn column_opt_f64(&self, name: &str) -> Result<Vec<Option<f64>>> {
        let j = self.column_index(name)?;
        self.rows
            .iter()
            .zip(&self.lines)
            .map(|(r, &line)| {
                let cell = r[j].as_str();
                if cell.is_empty() {
                    return Ok(None);
                }
                match cell.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(Some(v)),
                    Ok(_) => Err(Error::format(
                        &self.path,
                        format!("line {line}: column `{name}` holds {cell}, not a finite number"),
                    )),
                    Err(_) => Err(Error::format(
                        &self.path,
                        format!("line {line}: column `{name}` holds `{cell}`, not a number"),
                    )),
                }
            })
            .collect()
    }
}

/// Write numeric columns as CSV with a header line; all columns must have the same length.
/// Numbers are written with full `f64` precision (shortest round-trip form).
pub fn write_csv(path: impl AsRef<Path>, headers: &[&str], columns: &[&[f64]]) -> Result<()> {
    let path = path.as_ref();
    if headers.len() != columns.len() {
        return Err(Error::invalid(
            "table",
            format!("{} headers for {} columns", headers.len(), columns.len()),
        ));
    }
    let n = columns.first().map_or(0, |c| c.len());
    if columns.iter().any(|c| c.len() != n) {
        return Err(Error::invalid("table", "columns of different lengths"));
    }
    let mut out = String::with_capacity(n * columns.len() * 16 + 64);
    out.push_str(&headers.join(","));
    out.push('\n');
    for i in 0..n {
        for (j, c) in columns.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            out.push_str(&format!("{}", c[i]));
        }
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Table> {
        Table::parse(text, Path::new("x.csv"))
    }

    #[test]
    fn columns_are_found_by_name() {
        let t = parse("value, t\n1.5, 0\n2.5,1e-7\n").unwrap();
        assert_eq!(t.column_f64("t").unwrap(), vec![0.0, 1e-7]);
        assert_eq!(t.column_f64("value").unwrap(), vec![1.5, 2.5]);
    }

    #[test]
    fn comments_and_blank_lines_are_skipped() {
        let t = parse("# a profile\nt,ufs\n\n0,1\n# mid\n1,2\n").unwrap();
        assert_eq!(t.len(), 2);
    }

    #[test]
    fn missing_column_is_named() {
        let e = parse("t,v\n0,1\n").unwrap().column_f64("ufs").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("x.csv") && msg.contains("`ufs`") && msg.contains("t,v"),
            "{msg}"
        );
    }

    #[test]
    fn bad_cells_name_line_and_column() {
        let t = parse("t,ufs\n0,1\n1,abc\n2,nan\n").unwrap();
        let msg = t.column_f64("ufs").unwrap_err().to_string();
        assert!(msg.contains("line 3") && msg.contains("`abc`"), "{msg}");
        let t = parse("t,ufs\n0,1\n2,NaN\n").unwrap();
        let msg = t.column_f64("ufs").unwrap_err().to_string();
        assert!(msg.contains("not a finite number"), "{msg}");
    }

    #[test]
    fn empty_file_and_ragged_rows_are_errors() {
        assert!(parse("").unwrap_err().to_string().contains("empty"));
        assert!(parse("t,ufs\n0\n")
            .unwrap_err()
            .to_string()
            .contains("1 cells"));
    }

    #[test]
    fn optional_cells() {
        let t = parse("a,b\n1,\n2,3\n").unwrap();
        assert_eq!(t.column_opt_f64("b").unwrap(), vec![None, Some(3.0)]);
        assert!(t.column_f64("b").is_err());
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = std::env::temp_dir().join(format!("shockdic-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("r.csv");
        let t = [0.0, 1e-7, 2e-7];
        let v = [1.0 / 3.0, -2.5e-12, 7.0];
        write_csv(&p, &["t", "value"], &[&t, &v]).unwrap();
        let back = Table::read(&p).unwrap();
        assert_eq!(back.column_f64("t").unwrap(), t);
        assert_eq!(back.column_f64("value").unwrap(), v);
        std::fs::remove_dir_all(&dir).ok();
    }
}
