//! Training cases as rows of one shared [`ModelInput`] picked by index: oversampling repeats an index
//! instead of copying the case, and every model fitted in a run reads the same feature buffers.

use crate::{ModelError, ModelInput, Result};

/// Cases materialised at a time by [`Cases::map_chunks`] (a few MB of features).
const CHUNK_CASES: usize = 4096;

/// The cases of `input` at `rows`, in that order (repeats allowed), or all of `input`'s cases.
#[derive(Debug, Clone, Copy)]
pub struct Cases<'a> {
    input: &'a ModelInput,
    rows: Option<&'a [usize]>,
}

impl<'a> Cases<'a> {
    /// Every case of `input`, in order.
    pub fn all(input: &'a ModelInput) -> Self {
        Self { input, rows: None }
    }

    /// The cases of `input` at `rows`.
    pub fn picked(input: &'a ModelInput, rows: &'a [usize]) -> Self {
        Self { input, rows: Some(rows) }
    }

    /// The shared input the rows index.
    pub fn input(&self) -> &'a ModelInput {
        self.input
    }

    /// Number of cases (repeats counted).
    pub fn len(&self) -> usize {
        self.rows.map_or(self.input.len(), <[usize]>::len)
    }

    /// True without cases.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row in the shared input of case `k`.
    pub fn row(&self, k: usize) -> usize {
        self.rows.map_or(k, |r| r[k])
    }

    /// The rows in the shared input, case by case.
    pub fn rows(&self) -> impl Iterator<Item = usize> + 'a {
        let (rows, n) = (self.rows, self.input.len());
        (0..rows.map_or(n, <[usize]>::len)).map(move |k| rows.map_or(k, |r| r[k]))
    }

    /// Class of every case, in order.
    pub fn labels(&self) -> Vec<u8> {
        self.rows().map(|i| self.input.label[i]).collect()
    }

    /// Checks the shared input ([`ModelInput::validate`]) and that every row is one of its cases.
    pub fn validate(&self) -> Result<()> {
        self.input.validate()?;
        let n = self.input.len();
        match self.rows.and_then(|r| r.iter().find(|&&i| i >= n)) {
            Some(bad) => Err(ModelError::Input(format!("case row {bad} of an input with {n} cases"))),
            None => Ok(()),
        }
    }

    /// The cases copied into an input of their own (for models that need one; at scale a copy of the
    /// features).
    pub fn to_input(&self) -> ModelInput {
        match self.rows {
            None => self.input.clone(),
            Some(r) => self.input.select(r),
        }
    }

    /// `f` applied to the cases a few thousand at a time (each chunk copied into its own input), the
    /// results concatenated in case order: per-case work without a copy of all the cases.
    pub fn map_chunks<T>(&self, mut f: impl FnMut(&ModelInput) -> Result<Vec<T>>) -> Result<Vec<T>> {
        let mut out = Vec::with_capacity(self.len());
        let mut idx = Vec::with_capacity(CHUNK_CASES);
        let mut rows = self.rows().peekable();
        while rows.peek().is_some() {
            idx.clear();
            idx.extend(rows.by_ref().take(CHUNK_CASES));
            out.extend(f(&self.input.select(&idx))?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lane_change_problem;

    #[test]
    fn picked_cases_read_the_shared_rows_and_chunks_keep_case_order() {
        let input = lane_change_problem(10_000, 3, 1);
        let rows: Vec<usize> = (0..input.len()).rev().chain([3, 3, 7]).collect();
        let cases = Cases::picked(&input, &rows);
        assert_eq!(cases.len(), input.len() + 3);
        assert_eq!(cases.labels(), input.select(&rows).label);
        let ids = cases.map_chunks(|c| Ok(c.case_id.clone())).unwrap();
        assert_eq!(ids, input.select(&rows).case_id);
        assert_eq!(Cases::all(&input).map_chunks(|c| Ok(c.label.clone())).unwrap(), input.label);
        let bad = [input.len()];
        assert!(Cases::picked(&input, &bad).validate().is_err());
    }
}
