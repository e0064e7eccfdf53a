//! Per-cycle records as CSV.

use std::io::Write;

use crate::sim::CycleRecord;

/// Header of the per-cycle CSV (units in the names).
pub const RECORDS_CSV_HEADER: &str = "cycle,time_s,phase,ipoc,accepted,x_mm,true_x_mm,true_y_mm,true_z_mm,lateral_mm,normal_mm,along_track_mm,force_n,setpoint_n,corr_y_mm,corr_z_mm,corr_b_deg,force_offset_mm";

/// Writes the records, one row a cycle.
pub fn write_records_csv(w: &mut dyn Write, records: &[CycleRecord]) -> std::io::Result<()> {
    writeln!(w, "{RECORDS_CSV_HEADER}")?;
    for r in records {
        let phase = match r.phase {
            crate::force::Phase::Plunge => "plunge",
            crate::force::Phase::Weld => "weld",
            crate::force::Phase::Done => "done",
        };
        writeln!(
            w,
            "{},{:.3},{phase},{},{},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.2},{:.1},{:.4},{:.4},{:.5},{:.4}",
            r.cycle,
            r.time_s,
            r.ipoc,
            u8::from(r.accepted),
            r.x_mm,
            r.true_x_mm,
            r.true_y_mm,
            r.true_z_mm,
            r.lateral_mm,
            r.normal_mm,
            r.along_track_mm,
            r.force_n,
            r.setpoint_n,
            r.corr_y_mm,
            r.corr_z_mm,
            r.corr_b_deg,
            r.force_offset_mm
        )?;
    }
    Ok(())
}
