import { describe, expect, it } from 'vitest';
import type { Json } from '../src/api/types';
import { calibrationRows, imuLogSyncRows, isImuLogReport, reportNotes } from '../src/lib/report';

const IMULOG: Json = {
  notes: ['the 2-D model (eq. 3) assumes level driving: ...'],
  sync: {
    method: 'tag', rate_ppm: 12.6, logger_delay_s: 0.125, residual_offset_s: -0.131,
    residual_offset_source: 'estimate vs positions-derived course', total_latency_s: 0.256,
    time_offset_estimates: { positions: { offset_s: -0.131, sigma_quoted_s: 0.005, sigma_s: 0.004, peak_correlation: 0.9958 }, velocity: { error: 'no velocity columns' } },
    tag_start_gpst: '2025-07-08T19:34:21.854',
  },
  calibration: {
    accelerometer: { x: { bias_mg: 0.06, rest_residual_std_mg: 12.4 } },
    gyroscope: { z: { bias_deg_s: -0.1315, rest_residual_std_deg_s: 0.327 } },
    rest: { start_idx: 0, end_idx: 3500, duration_s: 35.0 },
    pitch_compensation: { method: 'attitude', tau_s: 10, pitch_max_deg: 9.4, roll_max_deg: 3.1, grade_causal: false },
    mounting_check: { residual_yaw_deg: -0.18, residual_yaw_sd_deg: 0.44, significant: false },
    notes: ['short rest phase (15 s, at least 10 s needed): ...'],
  },
};

describe('recording report', () => {
  it('collects the notes of the processing once each', () => {
    const n = reportNotes(IMULOG);
    expect(n).toHaveLength(2);
    expect(n[0]).toContain('2-D model');
    expect(reportNotes({ sync: { timing_note: 't0 +- 2 ms' }, notes: [] })).toEqual(['t0 +- 2 ms']);
    expect(reportNotes(null)).toEqual([]);
  });

  it('tells an IMU log from a DAQ run and shows its time base', () => {
    expect(isImuLogReport(IMULOG)).toBe(true);
    expect(isImuLogReport({ sync: { daq_clock_ppm: 38 } })).toBe(false);
    const rows = Object.fromEntries(imuLogSyncRows(IMULOG));
    expect(rows['time base']).toContain('.tag');
    expect(rows['residual offset (added to the IMU times)']).toContain('-0.131 s');
    expect(rows['offset estimate vs the GPS course from positions']).toBe('-0.131 s ± 0.005 s (peak correlation 0.9958)');
    expect(rows['offset estimate vs the GPS course from velocity']).toBe('no velocity columns');
  });

  it('calibration rows of an IMU log and of a DAQ run', () => {
    const rows = Object.fromEntries(calibrationRows((IMULOG as Record<string, Json>).calibration));
    expect(rows['accelerometer x']).toBe('rest offset 0.06 mg (bias and tilt), rest noise 12.40 mg');
    expect(rows['gyroscope z']).toContain('-0.1315 deg/s');
    expect(rows.slopes).toContain('pitch up to 9.4 deg');
    expect(rows['mounting check (yaw)']).toBe('-0.18 ± 0.44 deg (fine)');
    const daq = Object.fromEntries(calibrationRows({ accelerometer: { x: { k0_turn_on_V: -0.02135, k0_file_V: -0.01386, bias_vs_file_mg: -3.595 } }, rest: { duration_s: 179 } }));
    expect(daq['accelerometer x']).toBe('k0 turn-on -0.02135 V (file -0.01386 V, Δ -3.60 mg)');
    expect(daq['mounting check (yaw)']).toBeUndefined();
  });
});
