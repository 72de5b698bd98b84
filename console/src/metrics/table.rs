//! The paper's Tables II and III: a baseline block (baseline vs baseline, off the
//! diagonal) and a cross block (proposed vs baseline, full), each with the mean and
//! the sample standard deviation of its values.

use serde::Serialize;

/// Mean and sample (n − 1) standard deviation; `None` for fewer than two values.
pub fn mean_sd(values: &[f64]) -> (f64, Option<f64>) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, None);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, None);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, Some(var.sqrt()))
}

/// One matrix of a table: `rows[i][j]` compares row tree i with column tree j.
#[derive(Debug, Clone, Serialize)]
pub struct Block {
    pub rows: Vec<String>,
    pub cols: Vec<String>,
    /// `None` on the diagonal of the baseline block (a tree is not compared with itself).
    pub values: Vec<Vec<Option<f64>>>,
    pub mean: f64,
    pub sd: Option<f64>,
}

impl Block {
    /// Builds a block from a comparison function; `skip_diagonal` for baseline vs
    /// baseline. With `symmetric` (TED) the statistics take each pair once.
    pub fn build(
        rows: &[String],
        cols: &[String],
        skip_diagonal: bool,
        symmetric: bool,
        mut f: impl FnMut(usize, usize) -> f64,
    ) -> Block {
        let values: Vec<Vec<Option<f64>>> = (0..rows.len())
            .map(|i| {
                (0..cols.len())
                    .map(|j| (!(skip_diagonal && i == j)).then(|| f(i, j)))
                    .collect()
            })
            .collect();
        Block::from_values(rows.to_vec(), cols.to_vec(), values, symmetric)
    }

    /// `symmetric`: the block is a metric's matrix of one set against itself, and its
    /// statistics run over the distinct pairs (the upper triangle), as the paper's
    /// "0.800 ± 0.021 over the three distinct baseline pairs".
    pub fn from_values(
        rows: Vec<String>,
        cols: Vec<String>,
        values: Vec<Vec<Option<f64>>>,
        symmetric: bool,
    ) -> Block {
        let flat: Vec<f64> = values
            .iter()
            .enumerate()
            .flat_map(|(i, r)| {
                r.iter()
                    .enumerate()
                    .filter(move |(j, _)| !symmetric || *j > i)
                    .filter_map(|(_, v)| *v)
            })
            .collect();
        let (mean, sd) = mean_sd(&flat);
        Block {
            rows,
            cols,
            values,
            mean,
            sd,
        }
    }

    /// The mean of each row's values.
    pub fn row_means(&self) -> Vec<f64> {
        self.values
            .iter()
            .map(|r| mean_sd(&r.iter().flatten().copied().collect::<Vec<_>>()).0)
            .collect()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Markdown,
    Csv,
    Json,
}

fn cell(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.3}"))
}

fn pm(b: &Block) -> String {
    match b.sd {
        Some(sd) => format!("{:.3} ± {:.3}", b.mean, sd),
        None => format!("{:.3}", b.mean),
    }
}

/// A titled table of a baseline block and a proposed-vs-baseline block.
#[derive(Debug, Clone, Serialize)]
pub struct Table {
    pub title: String,
    pub baseline: Block,
    pub proposed: Block,
}

impl Table {
    pub fn render(&self, format: Format) -> String {
        match format {
            Format::Json => serde_json::to_string(self).unwrap_or_default(),
            Format::Csv => {
                let mut s = format!(
                    "table,block,row,{},row_mean\n",
                    self.baseline.cols.join(",")
                );
                for (name, b) in [("baseline", &self.baseline), ("proposed", &self.proposed)] {
                    for (i, r) in b.values.iter().enumerate() {
                        let cells: Vec<String> = r
                            .iter()
                            .map(|v| v.map_or(String::new(), |v| format!("{v:.6}")))
                            .collect();
                        s.push_str(&format!(
                            "{},{name},{},{},{:.6}\n",
                            csv(&self.title),
                            csv(&b.rows[i]),
                            cells.join(","),
                            b.row_means()[i]
                        ));
                    }
                    s.push_str(&format!(
                        "{},{name},mean,{},\n{},{name},sd,{},\n",
                        csv(&self.title),
                        format_args!("{:.6}", b.mean),
                        csv(&self.title),
                        b.sd.map_or(String::new(), |v| format!("{v:.6}"))
                    ));
                }
                s
            }
            Format::Markdown => {
                let mut s = format!(
                    "**{}**\n\n|  |  | {} | row mean |\n|---|---|{}---|\n",
                    self.title,
                    self.baseline.cols.join(" | "),
                    "---|".repeat(self.baseline.cols.len())
                );
                for (name, b) in [("baseline", &self.baseline), ("proposed", &self.proposed)] {
                    let means = b.row_means();
                    for (i, r) in b.values.iter().enumerate() {
                        let cells: Vec<String> = r.iter().map(|v| cell(*v)).collect();
                        let block = if i == 0 { name } else { "" };
                        s.push_str(&format!(
                            "| {block} | {} | {} | {:.3} |\n",
                            b.rows[i],
                            cells.join(" | "),
                            means[i]
                        ));
                    }
                }
                s.push_str(&format!(
                    "\nbaseline vs baseline: {}; proposed vs baseline: {}\n",
                    pm(&self.baseline),
                    pm(&self.proposed)
                ));
                s
            }
        }
    }
}

fn csv(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_table_ii_arithmetic() {
        // Table II: baseline pairs (distinct, symmetric) and the nine cross values.
        let names: Vec<String> = ["A", "B", "C"].map(String::from).to_vec();
        let base = [
            [None, Some(0.807), Some(0.817)],
            [Some(0.807), None, Some(0.776)],
            [Some(0.817), Some(0.776), None],
        ];
        let b = Block::from_values(
            names.clone(),
            names.clone(),
            base.iter().map(|r| r.to_vec()).collect(),
            true,
        );
        assert_eq!(
            pm(&b),
            "0.800 ± 0.021",
            "over the three distinct baseline pairs"
        );
        let cross = [
            [0.813, 0.774, 0.808],
            [0.828, 0.750, 0.762],
            [0.812, 0.875, 0.887],
        ];
        let p = Block::from_values(
            names.clone(),
            names,
            cross.iter().map(|r| r.map(Some).to_vec()).collect(),
            false,
        );
        assert_eq!(pm(&p), "0.812 ± 0.047", "over the nine cross pairs");
    }

    #[test]
    fn the_papers_table_iii_means() {
        // Node similarity is asymmetric: all six off-diagonal baseline values count.
        let names: Vec<String> = ["A", "B", "C"].map(String::from).to_vec();
        let base = [
            [None, Some(0.640), Some(0.595)],
            [Some(0.736), None, Some(0.618)],
            [Some(0.731), Some(0.666), None],
        ];
        let b = Block::from_values(
            names.clone(),
            names.clone(),
            base.iter().map(|r| r.to_vec()).collect(),
            false,
        );
        assert_eq!(format!("{:.3}", b.mean), "0.664");
        let cross = [
            [0.757, 0.726, 0.664],
            [0.724, 0.677, 0.674],
            [0.701, 0.657, 0.692],
        ];
        let p = Block::from_values(
            names.clone(),
            names,
            cross.iter().map(|r| r.map(Some).to_vec()).collect(),
            false,
        );
        assert_eq!(format!("{:.3}", p.mean), "0.697");
    }

    #[test]
    fn sample_standard_deviation() {
        assert_eq!(mean_sd(&[]).1, None);
        assert_eq!(mean_sd(&[1.0]).1, None);
        let (m, sd) = mean_sd(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((sd.unwrap() - 2f64.sqrt()).abs() < 1e-12);
    }
}
