//! The report as text: [`markdown`] for reading and [`latex`] for a paper (`tables.tex`, booktabs).
//!
//! Both renderings show, in order: the settings, the paper's "Comparison among different models" table
//! (row-normalised confusion per model), per-class and summary metrics with bootstrap intervals, honest
//! selection against `max_test_over_steps`, McNemar's tests, the impact tables, the labelling report (and the
//! ground-truth comparison) and the figures. Every table names the protocol, the split and the selection
//! rule; a result selected on the test split carries a † wherever it appears. Undefined numbers (NaN) are
//! written "–" (Markdown) or "--" (LaTeX). The output depends only on the data (maps are ordered, numbers
//! have a fixed number of decimals).

use std::collections::BTreeSet;

use crate::impact::GroupImpact;
use crate::metrics::{BootstrapCi, CLASS_NAMES, N_CLASSES};

/// The input types, re-exported so that `render::ReportData` works too.
pub use crate::data::*;

/// The two output formats.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Format {
    Markdown,
    Latex,
}

impl Format {
    fn dash(self) -> &'static str {
        match self {
            Format::Markdown => "–",
            Format::Latex => "--",
        }
    }
    fn percent(self) -> &'static str {
        match self {
            Format::Markdown => "%",
            Format::Latex => "\\%",
        }
    }
    /// Escapes user text for this format.
    fn text(self, s: &str) -> String {
        match self {
            Format::Markdown => s.replace('|', "\\|"),
            Format::Latex => latex_escape(s),
        }
    }
    fn dagger(self) -> &'static str {
        match self {
            Format::Markdown => " †",
            Format::Latex => "$^\\dagger$",
        }
    }
}

/// Escapes LaTeX's special characters.
pub fn latex_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '\\' => out.push_str("\\textbackslash{}"),
            '_' | '%' | '&' | '#' | '$' | '{' | '}' => {
                out.push('\\');
                out.push(ch);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            _ => out.push(ch),
        }
    }
    out
}

/// `x` with `decimals` decimals, without a sign on a value that rounds to zero; `None` for NaN / ±inf.
fn fixed(x: f64, decimals: usize) -> Option<String> {
    if !x.is_finite() {
        return None;
    }
    let s = format!("{x:.decimals$}");
    Some(if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    })
}

impl Format {
    /// A number with fixed decimals, the dash for NaN.
    fn num(self, x: f64, decimals: usize) -> String {
        fixed(x, decimals).unwrap_or_else(|| self.dash().to_string())
    }
    /// A share as a percentage with 2 decimals.
    fn pct(self, x: f64) -> String {
        fixed(100.0 * x, 2).map_or_else(|| self.dash().to_string(), |s| format!("{s}{}", self.percent()))
    }
    /// `0.9866 [0.9812, 0.9901]`, or the point alone without an interval.
    fn ci(self, x: f64, interval: Option<(f64, f64)>) -> String {
        match interval {
            Some((lo, hi)) => format!("{} [{}, {}]", self.num(x, 4), self.num(lo, 4), self.num(hi, 4)),
            None => self.num(x, 4),
        }
    }
    /// A p-value: 4 decimals, scientific below 10⁻⁴.
    fn p_value(self, p: f64) -> String {
        if !p.is_finite() {
            self.dash().to_string()
        } else if p == 0.0 {
            match self {
                Format::Markdown => "< 1e-300".to_string(),
                Format::Latex => "$<10^{-300}$".to_string(),
            }
        } else if p < 1e-4 {
            let s = format!("{p:.2e}");
            match self {
                Format::Markdown => s,
                Format::Latex => match s.split_once('e') {
                    Some((m, e)) => format!("${m}\\times 10^{{{e}}}$"),
                    None => s,
                },
            }
        } else {
            format!("{p:.4}")
        }
    }
    /// Model name with the † mark when selected on the test split.
    fn model(self, m: &ModelResult) -> String {
        format!("{}{}", self.text(&m.display), if m.flagged() { self.dagger() } else { "" })
    }
    /// Quantiles in seconds, one sentence fragment.
    fn quantiles(self, q: &Option<Quantiles>) -> String {
        match q {
            None => "not available".to_string(),
            Some(q) => format!(
                "n = {}, median {} s, 5th percentile {} s, 95th percentile {} s",
                q.n,
                self.num(q.median, 3),
                self.num(q.p5, 3),
                self.num(q.p95, 3)
            ),
        }
    }
}

/// Signed difference in percentage points, `+1.23`.
fn gap_pp(f: Format, honest: f64, max_test: f64) -> String {
    let d = 100.0 * (max_test - honest);
    match fixed(d, 2) {
        Some(s) if d > 0.0 && s != "0.00" => format!("+{s}"),
        Some(s) => s,
        None => f.dash().to_string(),
    }
}

/// Column alignment.
#[derive(Clone, Copy)]
enum Align {
    Left,
    Right,
}

/// A Markdown pipe table.
fn md_table(out: &mut String, header: &[&str], align: &[Align], rows: &[Vec<String>]) {
    out.push_str(&format!("| {} |\n", header.join(" | ")));
    let rule: Vec<&str> = align
        .iter()
        .map(|a| match a {
            Align::Left => "---",
            Align::Right => "---:",
        })
        .collect();
    out.push_str(&format!("|{}|\n", rule.join("|")));
    for row in rows {
        out.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    out.push('\n');
}

/// A LaTeX row `a & b & c \\`.
fn tex_row(cells: &[String]) -> String {
    format!("{} \\\\\n", cells.join(" & "))
}

/// A floating booktabs table around `body` (rows already joined, with `\midrule`s where wanted).
fn tex_table(
    out: &mut String,
    env: &str,
    colspec: &str,
    header: &[&str],
    body: &str,
    caption: &str,
    label: &str,
) {
    out.push_str(&format!(
        "\\begin{{{env}}}[htbp]\n\\centering\n\\begin{{tabular}}{{{colspec}}}\n\\toprule\n"
    ));
    out.push_str(&tex_row(&header.iter().map(|h| h.to_string()).collect::<Vec<_>>()));
    out.push_str("\\midrule\n");
    out.push_str(body);
    out.push_str("\\bottomrule\n\\end{tabular}\n");
    out.push_str(&format!("\\caption{{{caption}}}\n\\label{{{label}}}\n\\end{{{env}}}\n\n"));
}

/// The rendering context shared by both formats.
struct Ctx<'a> {
    data: &'a ReportData,
    f: Format,
}

impl Ctx<'_> {
    /// "protocol P, split S (detail)".
    fn scope(&self) -> String {
        let d = self.data;
        let detail = if d.split_detail.is_empty() {
            String::new()
        } else {
            format!(" ({})", self.f.text(&d.split_detail))
        };
        format!("protocol {}, split {}{}", self.f.text(&d.protocol), self.f.text(&d.split), detail)
    }

    /// The footnote explaining †, when any of `models` is flagged.
    fn dagger_note<'m>(&self, mut models: impl Iterator<Item = &'m ModelResult>) -> String {
        if !models.any(ModelResult::flagged) {
            return String::new();
        }
        let sel = self.f.text(MAX_TEST_OVER_STEPS);
        match self.f {
            Format::Markdown => format!(
                "† selected on the test split (`{sel}`: the maximum test accuracy over training steps, as in \
                 the authors' code); optimistic, not an honest estimate."
            ),
            Format::Latex => format!(
                " $^\\dagger$ selected on the test split ({sel}: the maximum test accuracy over training \
                 steps, as in the authors' code); optimistic, not an honest estimate."
            ),
        }
    }

    fn selection(&self, m: &ModelResult) -> String {
        self.f.text(&m.selection_label)
    }

    /// Bootstrap settings, e.g. "1000 resamples, seed 7".
    fn bootstrap_note(&self) -> String {
        let settings: BTreeSet<(usize, u64)> =
            self.data.models.iter().filter_map(|m| m.ci.as_ref()).map(|c| (c.resamples, c.seed)).collect();
        if settings.is_empty() {
            return "no bootstrap intervals were computed".to_string();
        }
        let list: Vec<String> = settings.iter().map(|(b, s)| format!("{b} resamples, seed {s}")).collect();
        let mut note = format!(
            "intervals: 95{} percentile bootstrap over the test cases ({})",
            self.f.percent(),
            list.join("; ")
        );
        if self.data.models.iter().any(|m| m.ci.is_none()) {
            note.push_str("; models without an interval were not bootstrapped");
        }
        note
    }

    fn settings_rows(&self) -> Vec<Vec<String>> {
        let d = self.data;
        let f = self.f;
        let split = if d.split_detail.is_empty() {
            f.text(&d.split)
        } else {
            format!("{} ({})", f.text(&d.split), f.text(&d.split_detail))
        };
        let times = match f {
            Format::Markdown => "×",
            Format::Latex => "$\\times$",
        };
        vec![
            vec!["Experiment".into(), f.text(&d.experiment)],
            vec!["Data source".into(), f.text(&d.data_source)],
            vec!["Protocol".into(), f.text(&d.protocol)],
            vec!["Split".into(), split],
            vec![
                "Oversampling of lane-change cases (training split only)".into(),
                format!("{times}{}", d.oversample_lc),
            ],
            vec!["Seed".into(), d.seed.to_string()],
        ]
    }

    /// Per model: the three rows (real keep / left / right) of row-normalised percentages.
    fn confusion_rows(&self, m: &ModelResult) -> [[String; N_CLASSES]; N_CLASSES] {
        m.metrics.row_normalised.map(|row| row.map(|x| self.f.pct(x)))
    }

    fn per_class_rows(&self) -> Vec<Vec<String>> {
        let f = self.f;
        let mut rows = Vec::new();
        for m in &self.data.models {
            let ci = m.ci.as_ref();
            for (k, class) in CLASS_NAMES.iter().enumerate() {
                rows.push(vec![
                    f.model(m),
                    self.selection(m),
                    class.to_string(),
                    m.metrics.support[k].to_string(),
                    f.ci(m.metrics.precision[k], ci.map(|c| c.precision[k])),
                    f.ci(m.metrics.recall[k], ci.map(|c| c.recall[k])),
                    f.ci(m.metrics.f1[k], ci.map(|c| c.f1[k])),
                ]);
            }
        }
        rows
    }

    fn summary_rows(&self) -> Vec<Vec<String>> {
        let f = self.f;
        self.data
            .models
            .iter()
            .map(|m| {
                let ci: Option<&BootstrapCi> = m.ci.as_ref();
                vec![
                    f.model(m),
                    self.selection(m),
                    m.metrics.n.to_string(),
                    f.ci(m.metrics.accuracy, ci.map(|c| c.accuracy)),
                    f.ci(m.metrics.macro_f1, ci.map(|c| c.macro_f1)),
                    f.ci(m.metrics.balanced_accuracy, ci.map(|c| c.balanced_accuracy)),
                    m.params.to_string(),
                    f.num(m.fit_seconds, 1),
                ]
            })
            .collect()
    }

    fn honest_rows(&self) -> Vec<Vec<String>> {
        let f = self.f;
        self.data
            .honest_vs_max_test()
            .into_iter()
            .map(|(h, x)| {
                vec![
                    f.text(&h.display),
                    self.selection(h),
                    f.pct(h.metrics.accuracy),
                    f.pct(x.metrics.accuracy),
                    gap_pp(f, h.metrics.accuracy, x.metrics.accuracy),
                    f.num(h.metrics.macro_f1, 4),
                    f.num(x.metrics.macro_f1, 4),
                    gap_pp(f, h.metrics.macro_f1, x.metrics.macro_f1),
                ]
            })
            .collect()
    }

    /// Display name (with †) of a model given by name and selection, falling back to the raw name.
    fn named(&self, name: &str, selection: &str) -> String {
        match self.data.find(name, selection) {
            Some(m) => self.f.model(m),
            None => {
                let mark = if selection == MAX_TEST_OVER_STEPS { self.f.dagger() } else { "" };
                format!("{}{mark}", self.f.text(name))
            }
        }
    }

    fn reference_display(&self) -> String {
        match self.data.reference_model() {
            Some(m) => format!("{} (selection: {})", self.f.model(m), self.selection(m)),
            None => self.f.text(&self.data.reference),
        }
    }

    fn mcnemar_rows(&self) -> Vec<Vec<String>> {
        let f = self.f;
        let reference = self.data.reference_model();
        self.data
            .mcnemar
            .iter()
            .map(|r| {
                let reference_name = match reference {
                    Some(m) if m.name == r.reference => f.model(m),
                    _ => f.text(&r.reference),
                };
                let selection = self
                    .data
                    .find(&r.other, &r.other_selection)
                    .map_or_else(|| f.text(&r.other_selection), |m| self.selection(m));
                vec![
                    reference_name,
                    self.named(&r.other, &r.other_selection),
                    selection,
                    r.result.b.to_string(),
                    r.result.c.to_string(),
                    f.num(r.result.chi2, 2),
                    f.p_value(r.result.p_exact),
                ]
            })
            .collect()
    }

    /// Whether the McNemar table involves a flagged result.
    fn mcnemar_flagged(&self) -> bool {
        self.data.reference_model().is_some_and(ModelResult::flagged)
            || self.data.mcnemar.iter().any(|r| {
                r.other_selection == MAX_TEST_OVER_STEPS
                    || self.data.find(&r.other, &r.other_selection).is_some_and(ModelResult::flagged)
            })
    }

    /// The impact model's display name (with †) and whether it is flagged.
    fn impact_model(&self, model: &str, selection_label: &str) -> (String, bool) {
        match self.data.models.iter().find(|m| m.name == model && m.selection_label == selection_label) {
            Some(m) => (self.f.model(m), m.flagged()),
            None => (self.f.text(model), false),
        }
    }

    fn speed_row(&self, group: &str, g: &GroupImpact) -> Vec<String> {
        let mut row =
            vec![group.to_string(), g.cases.to_string(), g.with_follower.to_string(), g.rated.to_string()];
        row.extend(g.share_rate_below.iter().map(|&s| self.f.pct(s)));
        row
    }

    fn safety_row(&self, group: &str, g: &GroupImpact) -> Vec<String> {
        vec![
            group.to_string(),
            g.classified.to_string(),
            self.f.pct(g.share_positive),
            self.f.pct(g.share_negative),
            self.f.pct(g.share_none),
        ]
    }

    fn truth_rows(&self) -> Vec<Vec<String>> {
        let f = self.f;
        match &self.data.truth {
            None => Vec::new(),
            Some(t) => vec![vec![
                t.truth_events.to_string(),
                t.matched.to_string(),
                f.num(t.recall, 4),
                f.num(t.precision, 4),
                f.num(t.kind_accuracy, 4),
                f.num(t.direction_accuracy, 4),
            ]],
        }
    }
}

/// Rows `(name, count)` of a count map, or one "none" row.
fn count_rows(f: Format, map: &std::collections::BTreeMap<String, u64>) -> Vec<Vec<String>> {
    if map.is_empty() {
        return vec![vec!["none".into(), "0".into()]];
    }
    map.iter().map(|(k, v)| vec![f.text(k), v.to_string()]).collect()
}

const CONFUSION_HEADER: [&str; 7] =
    ["Model", "Selection", "Real \\ Predicted", "Keep", "Left", "Right", "Overall accuracy"];
const PER_CLASS_HEADER: [&str; 7] = ["Model", "Selection", "Class", "Support", "Precision", "Recall", "F1"];
const SUMMARY_HEADER: [&str; 8] =
    ["Model", "Selection", "n", "Accuracy", "Macro-F1", "Balanced accuracy", "Params", "Fit (s)"];
const MCNEMAR_HEADER: [&str; 7] = ["Reference", "Other", "Selection", "b", "c", "χ²", "Exact p"];
const SPEED_HEADER: [&str; 8] =
    ["Group", "Cases", "With follower", "Rated", "< 0", "< −1 %", "< −2 %", "< −3 %"];
const SAFETY_HEADER: [&str; 5] = ["Group", "Classified", "Positive", "Negative", "None"];
const TRUTH_HEADER: [&str; 6] =
    ["Truth events", "Matched", "Recall", "Precision", "Kind accuracy", "Direction accuracy"];

/// The TN / FP explanation of the impact section.
const IMPACT_GROUPS: &str = "TN = predicted change and actual change, FP = predicted keep but actual change \
                             (the paper's naming), lane-change cases of the test split";

/// The report as Markdown.
pub fn markdown(data: &ReportData) -> String {
    use Align::{Left as L, Right as R};
    let c = Ctx { data, f: Format::Markdown };
    let f = c.f;
    let scope = c.scope();
    let mut out = format!("# Experiment report: {}\n\n", f.text(&data.experiment));
    md_table(&mut out, &["Setting", "Value"], &[L, L], &c.settings_rows());

    // The paper's table.
    out.push_str("## Comparison among different models\n\n");
    out.push_str(&format!(
        "Test split, {scope}. Row-normalised percentages: row = real class, column = predicted class; \
         selection rule per model.\n\n"
    ));
    let mut rows = Vec::new();
    for m in &data.models {
        for (k, cells) in c.confusion_rows(m).into_iter().enumerate() {
            let first = k == 0;
            let mut row = vec![
                if first { f.model(m) } else { String::new() },
                if first { c.selection(m) } else { String::new() },
                ["Keep", "Left", "Right"][k].to_string(),
            ];
            row.extend(cells);
            row.push(if first { f.pct(m.metrics.accuracy) } else { String::new() });
            rows.push(row);
        }
    }
    md_table(&mut out, &CONFUSION_HEADER, &[L, L, L, R, R, R, R], &rows);
    push_note(&mut out, &c.dagger_note(data.models.iter()));

    out.push_str("## Per-class metrics\n\n");
    out.push_str(&format!("Test split, {scope}; {}.\n\n", c.bootstrap_note()));
    md_table(&mut out, &PER_CLASS_HEADER, &[L, L, L, R, R, R, R], &c.per_class_rows());
    md_table(&mut out, &SUMMARY_HEADER, &[L, L, R, R, R, R, R, R], &c.summary_rows());
    out.push_str(
        "Macro-F1 and balanced accuracy average over the classes present in the test split; \
         precision of a class never predicted is 0.\n\n",
    );
    push_note(&mut out, &c.dagger_note(data.models.iter()));

    let honest = c.honest_rows();
    if !honest.is_empty() {
        out.push_str("## Honest selection vs max_test_over_steps\n\n");
        out.push_str(&format!(
            "Test split, {scope}. The same model selected without the test split and by the maximum test \
             accuracy over training steps (†); gap = max test − honest, in percentage points.\n\n"
        ));
        let header = [
            "Model",
            "Honest selection",
            "Accuracy (honest)",
            "Accuracy (max test †)",
            "Gap (pp)",
            "Macro-F1 (honest)",
            "Macro-F1 (max test †)",
            "Gap (pp)",
        ];
        md_table(&mut out, &header, &[L, L, R, R, R, R, R, R], &honest);
    }

    if !data.mcnemar.is_empty() {
        out.push_str("## McNemar tests\n\n");
        out.push_str(&format!(
            "Test split, {scope}. Reference: {}. b = reference right and other wrong, c = reference wrong and \
             other right; χ² with continuity correction; exact two-sided binomial p.\n\n",
            c.reference_display()
        ));
        md_table(&mut out, &MCNEMAR_HEADER, &[L, L, L, R, R, R, R], &c.mcnemar_rows());
        if c.mcnemar_flagged() {
            push_note(&mut out, &c.dagger_note(data.models.iter().filter(|m| m.flagged()).take(1)));
        }
    }

    if let Some(impact) = &data.impact {
        let (model, flagged) = c.impact_model(&impact.model, &impact.selection_label);
        out.push_str("## Lane-change impact on the follower in the target lane\n\n");
        out.push_str(&format!(
            "Model {model}, selection: {}; {scope}. {IMPACT_GROUPS}.\n\n",
            f.text(&impact.selection_label)
        ));
        out.push_str("### Speed change rate\n\n");
        out.push_str(
            "Share of rated cases (follower present, v_start > 0) whose speed change rate \
             (v_end − v_start)/v_start is below the threshold.\n\n",
        );
        let rows = vec![c.speed_row("TN", &impact.table.tn), c.speed_row("FP", &impact.table.fp)];
        md_table(&mut out, &SPEED_HEADER, &[L, R, R, R, R, R, R, R], &rows);
        out.push_str("### Safety (TTC of the follower)\n\n");
        out.push_str(
            "TTC_start > 0 and TTC_end ≤ 0: positive; TTC_start ≤ 0 and TTC_end > 0: negative; both ≤ 0: \
             none; both > 0: sign of TTC_end − TTC_start. TTC_end = 0 (no leader) counts as no collision \
             course.\n\n",
        );
        let rows = vec![c.safety_row("TN", &impact.table.tn), c.safety_row("FP", &impact.table.fp)];
        md_table(&mut out, &SAFETY_HEADER, &[L, R, R, R, R], &rows);
        if flagged {
            push_note(&mut out, &c.dagger_note(data.models.iter().filter(|m| m.flagged()).take(1)));
        }
    }

    let l = &data.labelling;
    out.push_str("## Labelling\n\n");
    out.push_str(&format!("Protocol {}, {} recordings.\n\n", f.text(&l.protocol), l.recordings));
    md_table(&mut out, &["Events", "Count"], &[L, R], &count_rows(f, &l.events));
    md_table(&mut out, &["Cases", "Count"], &[L, R], &count_rows(f, &l.cases));
    md_table(&mut out, &["Dropped", "Count"], &[L, R], &count_rows(f, &l.drops));
    out.push_str(&format!("t_start − t_cross: {}.\n\n", f.quantiles(&l.start_offset)));
    if let Some(t) = &data.truth {
        out.push_str("### Comparison with the ground truth\n\n");
        md_table(&mut out, &TRUTH_HEADER, &[R, R, R, R, R, R], &c.truth_rows());
        out.push_str(&format!("Absolute t_start error: {}.\n\n", f.quantiles(&t.start_error)));
    }

    if !data.figures.is_empty() {
        out.push_str("## Figures\n\n");
        for fig in &data.figures {
            let caption = fig.caption.replace(['[', ']'], "");
            out.push_str(&format!(
                "![{caption}]({path}.png)\n\n*{caption}* ([SVG]({path}.svg))\n\n",
                path = fig.path
            ));
        }
    }
    while out.ends_with("\n\n") {
        out.pop();
    }
    out
}

fn push_note(out: &mut String, note: &str) {
    if !note.is_empty() {
        out.push_str(note);
        out.push_str("\n\n");
    }
}

/// `\multirow{3}{*}{text}`.
fn multirow(text: &str) -> String {
    format!("\\multirow{{3}}{{*}}{{{text}}}")
}

/// The report's tables as LaTeX (`tables.tex`, to `\input` into a document that loads booktabs and multirow).
pub fn latex(data: &ReportData) -> String {
    let c = Ctx { data, f: Format::Latex };
    let f = c.f;
    let scope = c.scope();
    let mut out = String::from(
        "% Tables of the dlc experiment report, generated by dlc-report; do not edit.\n\
         % Requires \\usepackage{booktabs} and \\usepackage{multirow} (UTF-8 input for non-ASCII names).\n\n",
    );
    out.push_str(&format!("% Experiment: {}\n\n", f.text(&data.experiment)));
    let body: String = c.settings_rows().iter().map(|r| tex_row(r)).collect();
    tex_table(&mut out, "table", "ll", &["Setting", "Value"], &body, "Experiment settings.", "tab:settings");

    // The paper's table.
    let mut body = String::new();
    for (i, m) in data.models.iter().enumerate() {
        if i > 0 {
            body.push_str("\\midrule\n");
        }
        for (k, cells) in c.confusion_rows(m).into_iter().enumerate() {
            let first = k == 0;
            let mut row = vec![
                if first { multirow(&f.model(m)) } else { String::new() },
                if first { multirow(&c.selection(m)) } else { String::new() },
                ["Keep", "Left", "Right"][k].to_string(),
            ];
            row.extend(cells);
            row.push(if first { multirow(&f.pct(m.metrics.accuracy)) } else { String::new() });
            body.push_str(&tex_row(&row));
        }
    }
    let caption = format!(
        "Comparison among different models (test split, {scope}). Row-normalised percentages: row = real \
         class, column = predicted class.{}",
        c.dagger_note(data.models.iter())
    );
    let header = ["Model", "Selection", "Real", "Keep", "Left", "Right", "Overall accuracy"];
    tex_table(&mut out, "table*", "lllrrrr", &header, &body, &caption, "tab:our_model");

    let mut body = String::new();
    for (i, chunk) in c.per_class_rows().chunks(N_CLASSES).enumerate() {
        if i > 0 {
            body.push_str("\\midrule\n");
        }
        for row in chunk {
            body.push_str(&tex_row(row));
        }
    }
    let caption = format!(
        "Per-class metrics (test split, {scope}); {}.{}",
        c.bootstrap_note(),
        c.dagger_note(data.models.iter())
    );
    tex_table(&mut out, "table*", "lllrlll", &PER_CLASS_HEADER, &body, &caption, "tab:per_class");

    let body: String = c.summary_rows().iter().map(|r| tex_row(r)).collect();
    let caption = format!(
        "Summary metrics (test split, {scope}); {}. Macro-F1 and balanced accuracy average over the classes \
         present in the test split.{}",
        c.bootstrap_note(),
        c.dagger_note(data.models.iter())
    );
    tex_table(&mut out, "table*", "llrlllrr", &SUMMARY_HEADER, &body, &caption, "tab:summary");

    let honest = c.honest_rows();
    if !honest.is_empty() {
        let body: String = honest.iter().map(|r| tex_row(r)).collect();
        let header = [
            "Model",
            "Honest selection",
            "Acc. (honest)",
            "Acc. (max test$^\\dagger$)",
            "Gap (pp)",
            "Macro-F1 (honest)",
            "Macro-F1 (max test$^\\dagger$)",
            "Gap (pp)",
        ];
        let caption = format!(
            "Honest selection against {} (test split, {scope}); gap = max test $-$ honest, in percentage \
             points.{}",
            f.text(MAX_TEST_OVER_STEPS),
            c.dagger_note(data.models.iter().filter(|m| m.flagged()).take(1))
        );
        tex_table(&mut out, "table*", "llrrrrrr", &header, &body, &caption, "tab:honest_vs_max_test");
    }

    if !data.mcnemar.is_empty() {
        let body: String = c.mcnemar_rows().iter().map(|r| tex_row(r)).collect();
        let note = if c.mcnemar_flagged() {
            c.dagger_note(data.models.iter().filter(|m| m.flagged()).take(1))
        } else {
            String::new()
        };
        let caption = format!(
            "McNemar tests (test split, {scope}). Reference: {}. $b$ = reference right and other wrong, $c$ = \
             reference wrong and other right; $\\chi^2$ with continuity correction; exact two-sided binomial \
             $p$.{note}",
            c.reference_display()
        );
        let header = ["Reference", "Other", "Selection", "$b$", "$c$", "$\\chi^2$", "Exact $p$"];
        tex_table(&mut out, "table*", "lllrrrr", &header, &body, &caption, "tab:mcnemar");
    }

    if let Some(impact) = &data.impact {
        let (model, flagged) = c.impact_model(&impact.model, &impact.selection_label);
        let note = if flagged {
            c.dagger_note(data.models.iter().filter(|m| m.flagged()).take(1))
        } else {
            String::new()
        };
        let who = format!("model {model}, selection: {}; {scope}", f.text(&impact.selection_label));
        let body: String = [c.speed_row("TN", &impact.table.tn), c.speed_row("FP", &impact.table.fp)]
            .iter()
            .map(|r| tex_row(r))
            .collect();
        let caption = format!(
            "Speed change rate $(v_{{end}} - v_{{start}})/v_{{start}}$ of the following vehicle in the target \
             lane: share of rated cases (follower present, $v_{{start}} > 0$) below each threshold ({who}). \
             {IMPACT_GROUPS}.{note}"
        );
        let header = ["Group", "Cases", "With follower", "Rated", "$<0$", "$<-1\\%$", "$<-2\\%$", "$<-3\\%$"];
        tex_table(&mut out, "table", "lrrrrrrr", &header, &body, &caption, "tab:speed_change_rate");
        let body: String = [c.safety_row("TN", &impact.table.tn), c.safety_row("FP", &impact.table.fp)]
            .iter()
            .map(|r| tex_row(r))
            .collect();
        let caption = format!(
            "Safety impact on the following vehicle in the target lane from its TTC at $t_{{start}}$ and \
             $t_{{end}}$ ({who}); $\\mathrm{{TTC}}_{{end}} = 0$ (no leader) counts as no collision course. \
             {IMPACT_GROUPS}.{note}"
        );
        tex_table(&mut out, "table", "lrrrr", &SAFETY_HEADER, &body, &caption, "tab:ttc_change");
    }

    let l = &data.labelling;
    let mut body = String::new();
    for (title, map) in [("Events", &l.events), ("Cases", &l.cases), ("Dropped", &l.drops)] {
        if !body.is_empty() {
            body.push_str("\\midrule\n");
        }
        for row in count_rows(f, map) {
            body.push_str(&tex_row(&[title.to_string(), row[0].clone(), row[1].clone()]));
        }
    }
    let caption = format!(
        "Labelling (protocol {}, {} recordings). $t_{{start}} - t_{{cross}}$: {}.",
        f.text(&l.protocol),
        l.recordings,
        f.quantiles(&l.start_offset)
    );
    tex_table(&mut out, "table", "llr", &["", "Kind", "Count"], &body, &caption, "tab:labelling");
    if let Some(t) = &data.truth {
        let body: String = c.truth_rows().iter().map(|r| tex_row(r)).collect();
        let caption = format!(
            "Labelling against the ground truth; $|t_{{start}}$ error$|$: {}.",
            f.quantiles(&t.start_error)
        );
        let header = ["Truth events", "Matched", "Recall", "Precision", "Kind acc.", "Direction acc."];
        tex_table(&mut out, "table", "rrrrrr", &header, &body, &caption, "tab:truth");
    }

    if !data.figures.is_empty() {
        out.push_str("% Figures (PNG and SVG beside this file):\n");
        for fig in &data.figures {
            out.push_str(&format!(
                "% \\includegraphics[width=\\linewidth]{{{}.png}} % {}\n",
                fig.path,
                fig.caption.replace(['\n', '\r'], " ")
            ));
        }
    }
    while out.ends_with("\n\n") {
        out.pop();
    }
    out
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::impact::{FollowerObs, ImpactCase, ImpactGroup, ImpactTable};
    use crate::metrics::{Confusion, McNemar, Metrics, bootstrap};

    /// Labels `(truth, pred)` with the given confusion counts.
    fn labels(counts: [[u64; 3]; 3]) -> (Vec<u8>, Vec<u8>) {
        let (mut truth, mut pred) = (Vec::new(), Vec::new());
        for (t, row) in counts.iter().enumerate() {
            for (p, &n) in row.iter().enumerate() {
                for _ in 0..n {
                    truth.push(t as u8);
                    pred.push(p as u8);
                }
            }
        }
        (truth, pred)
    }

    fn model(
        name: &str,
        display: &str,
        selection: &str,
        label: &str,
        counts: [[u64; 3]; 3],
        with_ci: bool,
    ) -> ModelResult {
        let (truth, pred) = labels(counts);
        ModelResult {
            name: name.into(),
            display: display.into(),
            selection: selection.into(),
            selection_label: label.into(),
            uses_test: selection == MAX_TEST_OVER_STEPS,
            params: 12_345,
            fit_seconds: 61.25,
            metrics: Metrics::from_confusion(&Confusion { counts }),
            ci: with_ci.then(|| bootstrap(&truth, &pred, 200, 7).unwrap()),
            curves: vec![Curve {
                epoch: 1,
                train_loss: Some(0.5),
                valid_accuracy: Some(0.9),
                max_test_accuracy: None,
            }],
        }
    }

    fn fixture() -> ReportData {
        let follower =
            |v_start, v_end, ttc_start, ttc_end| Some(FollowerObs { v_start, v_end, ttc_start, ttc_end });
        let cases = [
            ImpactCase { case_id: 1, group: ImpactGroup::Tn, follower: follower(20.0, 19.5, 4.0, -2.0) },
            ImpactCase { case_id: 2, group: ImpactGroup::Tn, follower: follower(20.0, 20.5, -1.0, 3.0) },
            ImpactCase { case_id: 3, group: ImpactGroup::Tn, follower: follower(25.0, 24.0, 0.0, -1.0) },
            ImpactCase { case_id: 4, group: ImpactGroup::Tn, follower: None },
            ImpactCase { case_id: 5, group: ImpactGroup::Fp, follower: follower(22.0, 21.0, 5.0, 3.0) },
            ImpactCase { case_id: 6, group: ImpactGroup::Fp, follower: follower(22.0, 22.1, 3.0, 0.0) },
        ];
        ReportData {
            experiment: "quickstart".into(),
            data_source: "simulator (seed 7, 4 recordings)".into(),
            protocol: "paper".into(),
            split: "random".into(),
            split_detail: "90/10 by case".into(),
            oversample_lc: 16,
            seed: 7,
            models: vec![
                model(
                    "dsa_dlc",
                    "DSA-DLC (with DS of ego and surrounding)",
                    "best_validation",
                    "best validation",
                    [[989, 5, 6], [3, 97, 0], [3, 0, 97]],
                    true,
                ),
                model(
                    "dsa_dlc",
                    "DSA-DLC (with DS of ego and surrounding)",
                    MAX_TEST_OVER_STEPS,
                    "max test over steps",
                    [[995, 2, 3], [1, 99, 0], [2, 0, 98]],
                    true,
                ),
                model(
                    "logistic",
                    "Logistic_regression (C=1 & 100% #1)",
                    "last_epoch",
                    "last epoch",
                    [[900, 50, 50], [30, 70, 0], [0, 0, 0]],
                    false,
                ),
            ],
            reference: "dsa_dlc".into(),
            mcnemar: vec![
                McNemarRow {
                    reference: "dsa_dlc".into(),
                    other: "dsa_dlc".into(),
                    other_selection: MAX_TEST_OVER_STEPS.into(),
                    result: McNemar::from_counts(4, 12),
                },
                McNemarRow {
                    reference: "dsa_dlc".into(),
                    other: "logistic".into(),
                    other_selection: "last_epoch".into(),
                    result: McNemar::from_counts(160, 2),
                },
            ],
            impact: Some(ImpactSection {
                model: "dsa_dlc".into(),
                selection_label: "best validation".into(),
                table: ImpactTable::compute(&cases),
            }),
            labelling: LabellingSummary {
                protocol: "paper".into(),
                recordings: 4,
                events: BTreeMap::from([
                    ("dlc_left".into(), 120),
                    ("dlc_right".into(), 130),
                    ("mlc".into(), 9),
                ]),
                cases: BTreeMap::from([("keep".into(), 1000), ("left".into(), 100), ("right".into(), 100)]),
                drops: BTreeMap::from([("too_short".into(), 3)]),
                start_offset: Some(Quantiles { n: 250, median: -1.84, p5: -3.1, p95: -0.72 }),
            },
            truth: Some(TruthSummary {
                truth_events: 262,
                matched: 255,
                recall: 255.0 / 262.0,
                precision: 255.0 / 259.0,
                kind_accuracy: 0.98,
                direction_accuracy: 1.0,
                start_error: Some(Quantiles { n: 255, median: 0.12, p5: 0.0, p95: 0.64 }),
            }),
            figures: vec![
                Figure { caption: "Confusion of DSA-DLC".into(), path: "figures/confusion_dsa_dlc".into() },
                Figure { caption: "Training curves".into(), path: "figures/training_curves".into() },
            ],
        }
    }

    #[test]
    fn markdown_snapshot() {
        insta::assert_snapshot!("report_markdown", markdown(&fixture()));
    }

    #[test]
    fn latex_snapshot() {
        insta::assert_snapshot!("report_latex", latex(&fixture()));
    }

    fn parse_pct(cell: &str) -> f64 {
        cell.trim().trim_end_matches('%').parse().unwrap()
    }

    #[test]
    fn markdown_confusion_numbers_equal_the_metrics() {
        let data = fixture();
        let md = markdown(&data);
        let lines: Vec<&str> = md.lines().collect();
        for m in &data.models {
            let prefix = format!("| {} | {} | Keep |", Format::Markdown.model(m), m.selection_label);
            let at = lines.iter().position(|l| l.starts_with(&prefix)).unwrap_or_else(|| panic!("{prefix}"));
            for k in 0..3 {
                let cells: Vec<&str> = lines[at + k].trim_matches('|').split('|').collect();
                assert_eq!(cells[2].trim(), ["Keep", "Left", "Right"][k]);
                for p in 0..3 {
                    let expected = 100.0 * m.metrics.row_normalised[k][p];
                    if expected.is_nan() {
                        assert_eq!(cells[3 + p].trim(), "–");
                    } else {
                        assert!(
                            (parse_pct(cells[3 + p]) - expected).abs() <= 0.005 + 1e-9,
                            "{}",
                            lines[at + k]
                        );
                    }
                }
                if k == 0 {
                    assert!((parse_pct(cells[6]) - 100.0 * m.metrics.accuracy).abs() <= 0.005 + 1e-9);
                } else {
                    assert_eq!(cells[6].trim(), "");
                }
            }
        }
    }

    #[test]
    fn test_selected_results_are_flagged_everywhere() {
        let data = fixture();
        let md = markdown(&data);
        let flagged = "DSA-DLC (with DS of ego and surrounding) †";
        // confusion, per-class ×3, summary, McNemar "other"
        assert!(md.matches(flagged).count() >= 6, "{md}");
        assert!(md.contains("† selected on the test split"));
        let tex = latex(&data);
        assert!(tex.contains("DSA-DLC (with DS of ego and surrounding)$^\\dagger$"));
        assert!(tex.contains("selected on the test split"));
    }

    #[test]
    fn formatting_rules() {
        let f = Format::Markdown;
        assert_eq!(f.pct(f64::NAN), "–");
        assert_eq!(Format::Latex.pct(f64::NAN), "--");
        assert_eq!(f.pct(0.98664), "98.66%");
        assert_eq!(Format::Latex.pct(0.5), "50.00\\%");
        assert_eq!(f.num(-0.0001, 2), "0.00");
        assert_eq!(f.ci(0.98664, Some((0.98123, 0.99011))), "0.9866 [0.9812, 0.9901]");
        assert_eq!(f.p_value(0.0385742), "0.0386");
        assert_eq!(f.p_value(1.234e-7), "1.23e-7");
        assert_eq!(Format::Latex.p_value(1.234e-7), "$1.23\\times 10^{-7}$");
        assert_eq!(gap_pp(f, 0.95, 0.9612), "+1.12");
        assert_eq!(gap_pp(f, 0.95, 0.95), "0.00");
        assert_eq!(
            latex_escape("a_b 5% & #1 $x$ {y} ~^\\"),
            "a\\_b 5\\% \\& \\#1 \\$x\\$ \\{y\\} \\textasciitilde{}\\textasciicircum{}\\textbackslash{}"
        );
    }

    #[test]
    fn rendering_is_deterministic_and_handles_a_minimal_report() {
        let data = fixture();
        assert_eq!(markdown(&data), markdown(&data.clone()));
        let mut minimal = data;
        minimal.models.clear();
        minimal.mcnemar.clear();
        minimal.impact = None;
        minimal.truth = None;
        minimal.figures.clear();
        minimal.labelling.events.clear();
        let md = markdown(&minimal);
        assert!(md.contains("## Comparison among different models"));
        assert!(!md.contains("McNemar") && !md.contains("Honest selection"));
        assert!(md.contains("| none | 0 |"));
        let tex = latex(&minimal);
        assert!(tex.contains("\\bottomrule"));
    }
}
