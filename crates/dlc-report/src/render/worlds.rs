//! A multi-world report as text: [`worlds_markdown`] (its `report.md`: the findings table first, one column
//! per world, then the horizon figure and each world's settings and main numbers with a link to its
//! comparison) and [`findings_latex`] (its `tables.tex`).

use super::Format;
use super::compare::{md_table, tex_table};
use crate::compare::Comparison;
use crate::worlds::WorldsSummary;

fn header(f: Format, s: &WorldsSummary) -> Vec<String> {
    std::iter::once("finding".to_string()).chain(s.worlds.iter().map(|w| f.text(&w.name))).collect()
}

fn rows(f: Format, s: &WorldsSummary) -> Vec<Vec<String>> {
    finding_rows(f, &s.findings)
}

/// The findings as table rows: the finding, then one cell per world.
pub(super) fn finding_rows(f: Format, findings: &crate::findings::Findings) -> Vec<Vec<String>> {
    findings
        .rows
        .iter()
        .map(|r| std::iter::once(f.text(&r.finding)).chain(r.cells.iter().map(|c| f.text(&c.text))).collect())
        .collect()
}

/// Each arm of a world with the balanced accuracy of the findings' models (mean ± sd over seeds where the
/// arm has seeds, else the first seed).
fn world_rows(c: &Comparison, models: &[&str]) -> Vec<Vec<String>> {
    let f = Format::Markdown;
    c.arms
        .iter()
        .map(|a| {
            let mut row =
                vec![f.text(&a.name), format!("{} / {}", a.test_cases[1] + a.test_cases[2], a.test_cases[0])];
            for m in models {
                row.push(match a.models.iter().find(|x| x.name == *m && !x.flagged) {
                    None => f.dash().to_string(),
                    Some(x) => match &x.seeds {
                        Some(s) => format!(
                            "{} ± {} ({} seeds)",
                            f.num(s.balanced_accuracy.mean, 4),
                            f.num(s.balanced_accuracy.sd, 4),
                            s.seeds
                        ),
                        None => f.num(x.metrics.balanced_accuracy, 4),
                    },
                });
            }
            row
        })
        .collect()
}

/// The multi-world report as Markdown; `figure` is the horizon figure's path stem when drawn.
pub(crate) fn worlds_markdown(
    s: &WorldsSummary,
    comparisons: &[&Comparison],
    figure: Option<&str>,
) -> String {
    let f = Format::Markdown;
    let mut out = format!("# Experiment report: {} — {} worlds\n\n", f.text(&s.experiment), s.worlds.len());
    out.push_str(&format!("Data: {}. Seed {}.\n\n", f.text(&s.data_source), s.seed));
    out.push_str(
        "Each world is its own simulated data set (the same seed, other drivers or sensor), labelled, featured and \
         trained on its own; every number below is measured on it (test split, honest selection unless marked).\n\n",
    );
    out.push_str("## Findings\n\n");
    md_table(&mut out, &header(f, s), &rows(f, s));
    if let Some(stem) = figure {
        out.push_str(&format!(
            "![Balanced accuracy and lane-change recall of {} against where the lane-change window ends, one line \
             per world]({stem}.png)\n\n",
            f.text(&s.model)
        ));
    }
    out.push_str("## Worlds\n\n");
    let mut models: Vec<&str> = vec![s.model.as_str()];
    for r in ["dsa_dlc_no_ds", "dsa_dlc_oracle", "mobil"] {
        if r != s.model
            && comparisons.iter().any(|c| c.arms.iter().any(|a| a.models.iter().any(|m| m.name == r)))
        {
            models.push(r);
        }
    }
    for (w, c) in s.worlds.iter().zip(comparisons) {
        out.push_str(&format!("### {}\n\n{}\n\n", f.text(&w.name), f.text(&w.description)));
        let head: Vec<String> = ["arm", "test LC / keep"]
            .iter()
            .map(|x| x.to_string())
            .chain(models.iter().map(|m| format!("{m} bal. acc.")))
            .collect();
        md_table(&mut out, &head, &world_rows(c, &models));
        out.push_str(&format!("Full comparison: [{}]({})\n\n", w.link, w.link));
    }
    out
}

/// The findings table as LaTeX (booktabs, graphicx for `\resizebox`).
pub(crate) fn findings_latex(s: &WorldsSummary) -> String {
    let f = Format::Latex;
    let mut out = String::new();
    tex_table(
        &mut out,
        &header(f, s),
        &rows(f, s),
        &format!("Findings of {} in each world (simulated)", f.text(&s.experiment)),
        "tab:findings",
    );
    out
}
