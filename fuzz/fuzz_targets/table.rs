//! The CSV table reader: any text, then every column read as numbers and as optional numbers.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use shockdic::io::Table;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(table) = Table::parse(text, Path::new("fuzz.csv")) {
        let _ = table.len();
        for name in table.headers.clone() {
            let _ = table.column_index(&name);
            let _ = table.column_str(&name);
            let _ = table.column_f64(&name);
            let _ = table.column_opt_f64(&name);
        }
        let _ = table.column_f64("t");
    }
});
