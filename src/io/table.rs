//! Tables as people write them: a header line, then rows; columns are found by name, never
//! by position.
//!
//! A table is read whole (tables here are profiles and summaries, not image data).
//! Cells are trimmed; blank lines and lines starting with `#` are skipped; a UTF-8 byte-order
//! mark and Windows line ends (CRLF) are accepted, and every message names the line as an
//! editor numbers it (1-based, counting comments and blank lines).
//!
//! # Dialects
//!
//! The delimiter is detected from the header line, in this order: a tab, a semicolon, a
//! comma; a header with none of them is split at runs of whitespace (a header cell written
//! `Time (us)` stays one cell: a token starting with `(` or `[` joins the one before it).
//! Cells may be quoted with `"` (a doubled `""` inside is a quote). Where the delimiter is
//! not a comma, a numeric cell with one comma and no point is read with a decimal comma
//! (`0,5` = 0.5), as European spreadsheets export it.
//!
//! # Units in headers
//!
//! A header `NAME (UNIT)` or `NAME [UNIT]` is read in SI: the values are multiplied by the
//! unit's factor and the column takes the SI name of its quantity when NAME is one of the
//! aliases below (case, spaces, `_` and `-` ignored); otherwise it keeps NAME. A scaled
//! column is reported in [`Table::notes`] (the binary prints them on stderr). A header
//! without a unit is used as written: `time` is not `t` (the unit would be a guess).
//!
//! | quantity | units (factor to SI) | aliases → SI name |
//! |---|---|---|
//! | time | `s` 1, `ms` 1e-3, `us` `µs` `μs` 1e-6, `ns` 1e-9 | `t`, `time` → `t`; `rise`, `rise time`, `dt`, `Δt` → `rise_time_s` |
//! | velocity | `m/s` 1, `km/s` 1e3, `mm/us` `mm/µs` 1e3, `m/us` `m/µs` 1e6, `mm/ns` 1e6 | `ufs`, `u_fs`, `velocity`, `free surface velocity`, `vfs` → `ufs`; `up`, `u_p`, `particle velocity` → `up_mps`; `us`, `u_s`, `shock velocity` → `shock_velocity_mps` |
//! | length | `m` 1, `mm` 1e-3, `um` `µm` `μm` 1e-6, `nm` 1e-9 | `w`, `displacement`, `w_m` → `w_m` |
//! | stress | `Pa` 1, `kPa` 1e3, `MPa` 1e6, `GPa` 1e9 | `stress`, `sigma`, `σ` → `stress_pa` |
//! | rate | `1/s` 1, `/s` 1, `s^-1` 1 | `rate`, `strain rate`, `ε̇` → `strain_rate_per_s` |
//!
//! A header whose parenthesised text is not a unit of this table keeps its full text as its
//! name, and a lookup of a missing column then says which units are known. A numeric cell
//! that does not parse is an error naming the file, the line and the column — never a silent
//! NaN. An empty cell is allowed only where the caller asks for an optional column
//! ([`Table::column_opt_f64`]).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The column delimiter of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delimiter {
    /// `,`
    Comma,
    /// `;` (decimal commas allowed)
    Semicolon,
    /// a tab (decimal commas allowed)
    Tab,
    /// runs of spaces or tabs (decimal commas allowed)
    Whitespace,
}

impl Delimiter {
    fn name(self) -> &'static str {
        match self {
            Delimiter::Comma => "comma",
            Delimiter::Semicolon => "semicolon",
            Delimiter::Tab => "tab",
            Delimiter::Whitespace => "whitespace",
        }
    }
}

/// Physical quantity of a unit in a header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quantity {
    Time,
    Velocity,
    Length,
    Stress,
    Rate,
}

/// Units a header may carry: spelling, quantity, factor to SI.
const UNITS: &[(&str, Quantity, f64)] = &[
    ("s", Quantity::Time, 1.0),
    ("ms", Quantity::Time, 1e-3),
    ("us", Quantity::Time, 1e-6),
    ("µs", Quantity::Time, 1e-6),
    ("μs", Quantity::Time, 1e-6),
    ("ns", Quantity::Time, 1e-9),
    ("m/s", Quantity::Velocity, 1.0),
    ("km/s", Quantity::Velocity, 1e3),
    ("mm/us", Quantity::Velocity, 1e3),
    ("mm/µs", Quantity::Velocity, 1e3),
    ("mm/μs", Quantity::Velocity, 1e3),
    ("m/us", Quantity::Velocity, 1e6),
    ("m/µs", Quantity::Velocity, 1e6),
    ("m/μs", Quantity::Velocity, 1e6),
    ("mm/ns", Quantity::Velocity, 1e6),
    ("m", Quantity::Length, 1.0),
    ("mm", Quantity::Length, 1e-3),
    ("um", Quantity::Length, 1e-6),
    ("µm", Quantity::Length, 1e-6),
    ("μm", Quantity::Length, 1e-6),
    ("nm", Quantity::Length, 1e-9),
    ("pa", Quantity::Stress, 1.0),
    ("kpa", Quantity::Stress, 1e3),
    ("mpa", Quantity::Stress, 1e6),
    ("gpa", Quantity::Stress, 1e9),
    ("1/s", Quantity::Rate, 1.0),
    ("/s", Quantity::Rate, 1.0),
    ("s^-1", Quantity::Rate, 1.0),
    ("s-1", Quantity::Rate, 1.0),
];

/// Header names (normalised: lower case, no spaces, `_` or `-`) → SI column name, quantity.
const ALIASES: &[(&str, &str, Quantity)] = &[
    ("t", "t", Quantity::Time),
    ("time", "t", Quantity::Time),
    ("rise", "rise_time_s", Quantity::Time),
    ("risetime", "rise_time_s", Quantity::Time),
    ("dt", "rise_time_s", Quantity::Time),
    ("δt", "rise_time_s", Quantity::Time),
    ("ufs", "ufs", Quantity::Velocity),
    ("vfs", "ufs", Quantity::Velocity),
    ("velocity", "ufs", Quantity::Velocity),
    ("freesurfacevelocity", "ufs", Quantity::Velocity),
    ("up", "up_mps", Quantity::Velocity),
    ("particlevelocity", "up_mps", Quantity::Velocity),
    ("us", "shock_velocity_mps", Quantity::Velocity),
    ("shockvelocity", "shock_velocity_mps", Quantity::Velocity),
    ("w", "w_m", Quantity::Length),
    ("wm", "w_m", Quantity::Length),
    ("displacement", "w_m", Quantity::Length),
    ("stress", "stress_pa", Quantity::Stress),
    ("sigma", "stress_pa", Quantity::Stress),
    ("σ", "stress_pa", Quantity::Stress),
    ("rate", "strain_rate_per_s", Quantity::Rate),
    ("strainrate", "strain_rate_per_s", Quantity::Rate),
    ("ε̇", "strain_rate_per_s", Quantity::Rate),
];

fn quantity_name(q: Quantity) -> &'static str {
    match q {
        Quantity::Time => "time",
        Quantity::Velocity => "velocity",
        Quantity::Length => "length",
        Quantity::Stress => "stress",
        Quantity::Rate => "rate",
    }
}

/// The known units, for messages.
fn known_units() -> String {
    "s, ms, us, ns, m/s, km/s, mm/us, m, mm, um, Pa, MPa, GPa, 1/s".to_owned()
}

/// Split `Name (unit)` / `Name [unit]` into the name and the unit.
fn split_unit(header: &str) -> Option<(&str, &str)> {
    let (open, close) = if header.ends_with(')') {
        ('(', ')')
    } else if header.ends_with(']') {
        ('[', ']')
    } else {
        return None;
    };
    let i = header.rfind(open)?;
    let name = header[..i].trim();
    let unit = header[i + open.len_utf8()..header.len() - close.len_utf8()].trim();
    if name.is_empty() || unit.is_empty() {
        return None;
    }
    Some((name, unit))
}

fn normalise(name: &str) -> String {
    name.chars()
        .filter(|c| !matches!(c, ' ' | '_' | '-'))
        .flat_map(char::to_lowercase)
        .collect()
}

/// A header cell read: the column name, the factor to SI, and a note when it was scaled.
fn read_header(raw: &str) -> Result<(String, f64, Option<String>), String> {
    let Some((name, unit)) = split_unit(raw) else {
        return Ok((raw.to_owned(), 1.0, None));
    };
    let unit_l = unit.to_lowercase().replace(' ', "");
    let Some(&(_, q, factor)) = UNITS.iter().find(|(u, _, _)| {
        // `m` (metre) and `M` are the only case-sensitive pair that matters: MPa vs mPa is
        // never meant as milli, so compare lower-cased.
        *u == unit_l
    }) else {
        return Ok((raw.to_owned(), 1.0, None));
    };
    let si = match ALIASES.iter().find(|(a, _, _)| *a == normalise(name)) {
        Some(&(_, si, aq)) if aq == q => si.to_owned(),
        Some(&(_, si, aq)) => {
            return Err(format!(
                "header `{raw}`: `{name}` is a {} (`{si}`) but `{unit}` is a unit of {}; \
                 correct the unit",
                quantity_name(aq),
                quantity_name(q)
            ))
        }
        None => name.to_owned(),
    };
    let note =
        (factor != 1.0).then(|| format!("column `{raw}` read as `{si}` in SI (× {factor:e})"));
    Ok((si, factor, note))
}

/// Split one line into cells with a character delimiter, honouring `"` quotes.
fn split_quoted(line: &str, delim: char) -> Result<Vec<String>, String> {
    let mut cells = Vec::new();
    let mut cell = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    cell.push('"');
                    chars.next();
                } else {
                    quoted = false;
                }
            } else {
                cell.push(c);
            }
        } else if c == '"' && cell.trim().is_empty() {
            cell.clear();
            quoted = true;
        } else if c == delim {
            cells.push(cell.trim().to_owned());
            cell.clear();
        } else {
            cell.push(c);
        }
    }
    if quoted {
        return Err("a quoted cell is not closed (add the closing `\"`)".to_owned());
    }
    cells.push(cell.trim().to_owned());
    Ok(cells)
}

fn split_line(line: &str, delim: Delimiter, header: bool) -> Result<Vec<String>, String> {
    match delim {
        Delimiter::Comma => split_quoted(line, ','),
        Delimiter::Semicolon => split_quoted(line, ';'),
        Delimiter::Tab => split_quoted(line, '\t'),
        Delimiter::Whitespace => {
            let mut cells: Vec<String> = Vec::new();
            for tok in line.split_whitespace() {
                match cells.last_mut() {
                    Some(last) if header && (tok.starts_with('(') || tok.starts_with('[')) => {
                        last.push(' ');
                        last.push_str(tok);
                    }
                    _ => cells.push(tok.to_owned()),
                }
            }
            Ok(cells)
        }
    }
}

fn detect(header: &str) -> Delimiter {
    if header.contains('\t') {
        Delimiter::Tab
    } else if header.contains(';') {
        Delimiter::Semicolon
    } else if header.contains(',') {
        Delimiter::Comma
    } else {
        Delimiter::Whitespace
    }
}

/// A table held in memory: the header and the rows as strings.
#[derive(Debug, Clone)]
pub struct Table {
    /// Where the table came from (used in error messages).
    pub path: PathBuf,
    /// Column names after the unit mapping (see the module docs), trimmed.
    pub headers: Vec<String>,
    /// The header cells as written in the file.
    pub raw_headers: Vec<String>,
    /// Factor to SI of each column (1 where the header has no unit or an SI one).
    pub scales: Vec<f64>,
    /// Rows of trimmed cells; each row has `headers.len()` cells.
    pub rows: Vec<Vec<String>>,
    /// 1-based line number in the file of each row (for messages).
    pub lines: Vec<usize>,
    /// The detected delimiter.
    pub delimiter: Delimiter,
    /// What was converted (scaled columns), one sentence each, for stderr.
    pub notes: Vec<String>,
}

impl Table {
    /// Read a table file with a header line.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let text = String::from_utf8(bytes).map_err(|e| {
            Error::format(
                path,
                format!(
                    "not UTF-8 text (byte {}): save the table as UTF-8 (or plain ASCII) CSV",
                    e.utf8_error().valid_up_to()
                ),
            )
        })?;
        Self::parse(&text, path)
    }

    /// Parse table text; `path` names the source in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut content = text
            .split('\n')
            .enumerate()
            .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
            .filter(|(_, l)| {
                let t = l.trim();
                !t.is_empty() && !t.starts_with('#')
            });
        let (hline, header) = content.next().ok_or_else(|| {
            Error::format(
                path,
                "the file is empty: expected a header line and data rows",
            )
        })?;
        let delimiter = detect(header);
        let at = |line: usize, m: String| Error::format(path, format!("line {line}: {m}"));
        let raw_headers = split_line(header, delimiter, true).map_err(|m| at(hline, m))?;
        let mut headers = Vec::with_capacity(raw_headers.len());
        let mut scales = Vec::with_capacity(raw_headers.len());
        let mut notes = Vec::new();
        for (j, raw) in raw_headers.iter().enumerate() {
            if raw.is_empty() {
                return Err(at(
                    hline,
                    format!("header cell {} is empty: give every column a name", j + 1),
                ));
            }
            let (name, scale, note) = read_header(raw).map_err(|m| at(hline, m))?;
            if let Some(k) = headers.iter().position(|h| *h == name) {
                let first: &String = &raw_headers[k];
                return Err(at(
                    hline,
                    if first == raw {
                        format!("column `{raw}` appears twice in the header; rename one")
                    } else {
                        format!("columns `{first}` and `{raw}` both mean `{name}`; keep one")
                    },
                ));
            }
            headers.push(name);
            scales.push(scale);
            notes.extend(note);
        }
        let mut rows = Vec::new();
        let mut lines = Vec::new();
        for (line, l) in content {
            let cells = split_line(l, delimiter, false).map_err(|m| at(line, m))?;
            if cells.iter().all(String::is_empty) {
                continue;
            }
            if cells.len() != headers.len() {
                return Err(at(
                    line,
                    format!(
                        "{} cells but the header (line {hline}) has {} columns, {} separated; \
                         make every row as long as the header",
                        cells.len(),
                        headers.len(),
                        delimiter.name()
                    ),
                ));
            }
            rows.push(cells);
            lines.push(line);
        }
        Ok(Table {
            path: path.to_owned(),
            headers,
            raw_headers,
            scales,
            rows,
            lines,
            delimiter,
            notes,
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

    /// True when the table has a column of this (SI) name.
    pub fn has(&self, name: &str) -> bool {
        self.headers.iter().any(|h| h == name)
    }

    /// Index of a column by name, or an error listing the columns present and saying how to
    /// name the column.
    pub fn column_index(&self, name: &str) -> Result<usize> {
        self.headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::MissingColumn {
                path: self.path.clone(),
                column: name.to_owned(),
                found: self.raw_headers.join(","),
                hint: self.hint(name),
            })
    }

    fn hint(&self, name: &str) -> String {
        let unit_of = |n: &str| {
            ALIASES
                .iter()
                .find(|(_, si, _)| *si == n)
                .map(|&(_, _, q)| q)
        };
        let same_alias = self.raw_headers.iter().find(|h| {
            split_unit(h).is_none()
                && ALIASES
                    .iter()
                    .any(|(a, si, _)| *si == name && *a == normalise(h))
        });
        if let Some(h) = same_alias {
            let example = match unit_of(name) {
                Some(Quantity::Time) => "s",
                Some(Quantity::Velocity) => "m/s",
                Some(Quantity::Length) => "m",
                Some(Quantity::Stress) => "Pa",
                Some(Quantity::Rate) => "1/s",
                None => "SI",
            };
            return format!(
                "; column `{h}` has no unit: rename it `{name}` or write its unit, e.g. \
                 `{h} ({example})`"
            );
        }
        if let Some(h) = self
            .raw_headers
            .iter()
            .find(|h| split_unit(h).is_some() && self.headers.contains(h))
        {
            return format!(
                "; the unit in `{h}` is not one shockdic knows ({}): convert the column to SI \
                 or use one of them",
                known_units()
            );
        }
        format!("; add a column named `{name}` (or a header with a unit, e.g. `Time (us)`)")
    }

    /// The string cells of a column.
    pub fn column_str(&self, name: &str) -> Result<Vec<&str>> {
        let j = self.column_index(name)?;
        Ok(self.rows.iter().map(|r| r[j].as_str()).collect())
    }

    /// A numeric column in SI; every cell must hold a finite number.
    pub fn column_f64(&self, name: &str) -> Result<Vec<f64>> {
        self.column_opt_f64(name)?
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                v.ok_or_else(|| {
                    Error::format(
                        &self.path,
                        format!(
                            "line {}: column `{name}` is empty; fill it in or remove the row",
                            self.lines[i]
                        ),
                    )
                })
            })
            .collect()
    }

    /// A numeric column in SI whose cells may be empty (`None`); a non-empty cell must hold
    /// a finite number.
    pub fn column_opt_f64(&self, name: &str) -> Result<Vec<Option<f64>>> {
        let j = self.column_index(name)?;
        let scale = self.scales[j];
        let decimal_comma = self.delimiter != Delimiter::Comma;
        self.rows
            .iter()
            .zip(&self.lines)
            .map(|(r, &line)| {
                let cell = r[j].as_str();
                if cell.is_empty() {
                    return Ok(None);
                }
                let parsed = cell.parse::<f64>().or_else(|e| {
                    if decimal_comma && cell.matches(',').count() == 1 && !cell.contains('.') {
                        cell.replace(',', ".").parse::<f64>()
                    } else {
                        Err(e)
                    }
                });
                match parsed {
                    Ok(v) if v.is_finite() => Ok(Some(v * scale)),
                    Ok(_) => Err(Error::format(
                        &self.path,
                        format!("line {line}: column `{name}` holds {cell}, not a finite number"),
                    )),
                    Err(_) => Err(Error::format(
                        &self.path,
                        format!(
                            "line {line}: column `{name}` holds `{cell}`, not a number{}",
                            if self.delimiter == Delimiter::Comma && cell.contains(',') {
                                ""
                            } else if cell.contains(',') && cell.contains('.') {
                                " (thousands separators are not read: remove them)"
                            } else {
                                ""
                            }
                        ),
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
    crate::io::safe::write_atomic(path, out)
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
