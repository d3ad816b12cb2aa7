//! The logistic baseline's solve: the multinomial loss and its gradient summed in f64 over rows read one at
//! a time from the caller's f32 features (never copied into a matrix of their own), minimised by argmin's
//! L-BFGS with the More–Thuente line search and memory 10, the solver and settings linfa-logistic uses.

use std::sync::Mutex;

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use dlc_core::N_CLASSES;
use ndarray016::Array1;
use rayon::prelude::*;

use crate::{ModelError, Result};

/// Rows per parallel job; the partial sums are added in job order, so the result does not depend on the
/// number of threads.
const ROWS_PER_JOB: usize = 2048;

/// A point of the parameters with the penalised loss and its gradient there.
type Evaluation = (Array1<f64>, f64, Array1<f64>);

/// Appends the standardised row `i` (all columns) to the buffer.
pub(crate) type FillRow<'a> = &'a (dyn Fn(usize, &mut Vec<f32>) + Sync);

/// `Σ_i −log softmax(x_i·W + b)[y_i] + α/2·|W|²` over the rows, parameters flattened as linfa lays them
/// out: `(columns + 1) × classes`, row-major, the intercepts last.
pub(crate) struct Objective<'a> {
    pub fill: FillRow<'a>,
    /// Column of each label in the parameters (`usize::MAX`: a class absent from training).
    pub class_col: [usize; N_CLASSES],
    pub labels: &'a [u8],
    /// The columns fitted (the others have zero weight).
    pub kept: &'a [usize],
    pub classes: usize,
    pub alpha: f64,
    /// The last evaluation (argmin asks for the cost and the gradient at the same point separately).
    last: Mutex<Option<Evaluation>>,
}

impl<'a> Objective<'a> {
    pub fn new(
        fill: FillRow<'a>,
        labels: &'a [u8],
        present: &[u8],
        kept: &'a [usize],
        alpha: f64,
    ) -> Objective<'a> {
        let mut class_col = [usize::MAX; N_CLASSES];
        for (c, &class) in present.iter().enumerate() {
            class_col[usize::from(class)] = c;
        }
        Objective { fill, class_col, labels, kept, classes: present.len(), alpha, last: Mutex::new(None) }
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        (self.kept.len() + 1) * self.classes
    }

    /// The summed cross-entropy (without the penalty) and its gradient at `p`.
    pub fn data_loss(&self, p: &[f64]) -> (f64, Vec<f64>) {
        let (m, k) = (self.kept.len(), self.classes);
        let jobs: Vec<(f64, Vec<f64>)> = (0..self.labels.len().div_ceil(ROWS_PER_JOB))
            .into_par_iter()
            .map(|job| {
                let mut grad = vec![0f64; (m + 1) * k];
                let mut loss = 0f64;
                let mut row = Vec::new();
                let mut x = vec![0f64; m];
                let end = ((job + 1) * ROWS_PER_JOB).min(self.labels.len());
                for i in job * ROWS_PER_JOB..end {
                    row.clear();
                    (self.fill)(i, &mut row);
                    for (xr, &j) in x.iter_mut().zip(self.kept) {
                        *xr = f64::from(row[j]);
                    }
                    let mut h = [0f64; N_CLASSES];
                    for (r, &xr) in x.iter().enumerate() {
                        for (hc, w) in h[..k].iter_mut().zip(&p[r * k..(r + 1) * k]) {
                            *hc += xr * w;
                        }
                    }
                    for (hc, b) in h[..k].iter_mut().zip(&p[m * k..]) {
                        *hc += b;
                    }
                    let max = h[..k].iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
                    let lse = max + h[..k].iter().map(|v| (v - max).exp()).sum::<f64>().ln();
                    let y = self.class_col[usize::from(self.labels[i])];
                    loss += lse - h[y];
                    let mut diff = [0f64; N_CLASSES];
                    for (c, (dc, hc)) in diff[..k].iter_mut().zip(&h).enumerate() {
                        *dc = (hc - lse).exp() - if c == y { 1.0 } else { 0.0 };
                    }
                    for (r, &xr) in x.iter().enumerate() {
                        for (g, d) in grad[r * k..(r + 1) * k].iter_mut().zip(&diff[..k]) {
                            *g += xr * d;
                        }
                    }
                    for (g, d) in grad[m * k..].iter_mut().zip(&diff[..k]) {
                        *g += d;
                    }
                }
                (loss, grad)
            })
            .collect();
        let mut grad = vec![0f64; (m + 1) * k];
        let mut loss = 0f64;
        for (l, g) in jobs {
            loss += l;
            for (a, b) in grad.iter_mut().zip(g) {
                *a += b;
            }
        }
        (loss, grad)
    }

    /// The penalised loss and its gradient at `p`, from the last evaluation when `p` is the same point.
    fn eval(&self, p: &Array1<f64>) -> (f64, Array1<f64>) {
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((q, cost, grad)) = last.as_ref()
            && q == p
        {
            return (*cost, grad.clone());
        }
        let w = p.as_slice().map(<[f64]>::to_vec).unwrap_or_else(|| p.to_vec());
        let (mut cost, mut grad) = self.data_loss(&w);
        let penalised = self.kept.len() * self.classes;
        for (g, v) in grad[..penalised].iter_mut().zip(&w) {
            cost += 0.5 * self.alpha * v * v;
            *g += self.alpha * v;
        }
        let grad = Array1::from(grad);
        *last = Some((p.clone(), cost, grad.clone()));
        (cost, grad)
    }
}

impl CostFunction for Objective<'_> {
    type Param = Array1<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        Ok(self.eval(p).0)
    }
}

impl Gradient for Objective<'_> {
    type Param = Array1<f64>;
    type Gradient = Array1<f64>;
    fn gradient(&self, p: &Self::Param) -> std::result::Result<Array1<f64>, argmin::core::Error> {
        Ok(self.eval(p).1)
    }
}

/// Minimises `objective` from `init` by L-BFGS (at most `max_iterations`, stopping when the gradient's L2
/// norm is below `tolerance`); returns the best parameters seen (the start when no step was taken).
pub(crate) fn minimise(
    objective: Objective<'_>,
    init: Vec<f64>,
    max_iterations: u64,
    tolerance: f64,
    model: &str,
) -> Result<Vec<f64>> {
    let fail = |e: argmin::core::Error| ModelError::Fit { model: model.into(), message: e.to_string() };
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), 10).with_tolerance_grad(tolerance).map_err(fail)?;
    let start = Array1::from(init);
    let result = Executor::new(objective, solver)
        .configure(|state| state.param(start.clone()).max_iters(max_iterations))
        .run()
        .map_err(fail)?;
    Ok(result.state().get_best_param().unwrap_or(&start).to_vec())
}
