//! The independent segments against the vendor's own outputs (see [`crate::vendor`]).

use super::SegmentResults;

/// The independent-segment model's value of a vendor series (gaitlab's convention).
pub fn ours(s: &crate::vendor::VendorSeries, seg: &SegmentResults) -> Option<Vec<f64>> {
    let o = seg.output(&s.output)?;
    Some(o.iter().map(|v| s.factor * v[s.component]).collect())
}

/// Agreement of every vendor series with the independent-segment model's values.
pub fn compare(
    vendor: &[crate::vendor::VendorSeries],
    seg: &SegmentResults,
    tables: &crate::model::ModelTables,
    prepared: &crate::signal::Prepared,
) -> Vec<crate::vendor::Agreement> {
    vendor
        .iter()
        .filter_map(|s| {
            let mine = ours(s, seg)?;
            crate::vendor::agreement(s, &mine, &seg.frames, tables, prepared, "segments")
        })
        .collect()
}
