//! CSV as the service writes it: every table it exports goes through [`Sheet`], so that no
//! cell can act as a spreadsheet formula. Free text reaches exports from anonymous
//! respondents (questionnaire answers) and from every lab member (names, notes), and a cell
//! such as `=HYPERLINK(…)` would run when a researcher opens the file in Excel or
//! LibreOffice. Following OWASP's rule, a cell that begins with `=`, `+`, `-`, `@`, a tab or
//! a carriage return gets a leading `'`, unless it is a plain number (`-0.5` stays a number).

use std::borrow::Cow;

/// A cell as written: neutralised when it could start a formula.
pub fn cell(value: &str) -> Cow<'_, str> {
    let risky = value.starts_with(['=', '+', '-', '@', '\t', '\r']);
    if risky && value.parse::<f64>().is_err() {
        Cow::Owned(format!("'{value}"))
    } else {
        Cow::Borrowed(value)
    }
}

/// A CSV table in memory, row by row (the header is the first row).
pub struct Sheet(csv::Writer<Vec<u8>>);

impl Default for Sheet {
    fn default() -> Self {
        Sheet(csv::Writer::from_writer(Vec::new()))
    }
}

impl Sheet {
    pub fn row<I, S>(&mut self, cells: I)
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        // Writing to memory cannot fail.
        self.0
            .write_record(cells.into_iter().map(|c| cell(c.as_ref()).into_owned()))
            .expect("in memory");
    }

    pub fn finish(self) -> Vec<u8> {
        self.0.into_inner().expect("in memory")
    }
}

/// A header and records as CSV text in memory.
pub fn csv_bytes(header: Vec<String>, records: impl Iterator<Item = Vec<String>>) -> Vec<u8> {
    let mut out = Vec::new();
    write_csv(&mut out, header, records).expect("in memory");
    out
}

/// A header and records as CSV text into `out`, row by row: a table too large to hold
/// (a million-frame video's regions) streams through a small buffer.
pub fn write_csv(
    out: impl std::io::Write,
    header: Vec<String>,
    records: impl Iterator<Item = Vec<String>>,
) -> std::io::Result<()> {
    let mut writer = csv::Writer::from_writer(out);
    for record in std::iter::once(header).chain(records) {
        writer.write_record(record.iter().map(|c| cell(c).into_owned()))?;
    }
    writer.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formulas_are_neutralised_and_numbers_are_not() {
        for risky in [
            "=1+1",
            "+cmd|' /C calc'!A0",
            "-2+3",
            "@SUM(A1)",
            "\tx",
            "\r=x",
        ] {
            assert_eq!(cell(risky), format!("'{risky}"), "{risky:?}");
        }
        for plain in ["-0.5", "+3", "-60", "1e-3", "plain text", "a=b", ""] {
            assert_eq!(cell(plain), plain, "{plain:?}");
        }
        let mut sheet = Sheet::default();
        sheet.row(["answer", "n"]);
        sheet.row(["=HYPERLINK(\"http://x\",\"y\")", "-1"]);
        assert_eq!(
            String::from_utf8(sheet.finish()).unwrap(),
            "answer,n\n\"'=HYPERLINK(\"\"http://x\"\",\"\"y\"\")\",-1\n"
        );
    }
}
