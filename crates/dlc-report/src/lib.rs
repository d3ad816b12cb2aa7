//! Evaluation metrics, impact tables and the rendered experiment report.
