/**
 * The upload form builder (src/lib/metaform.ts) on the formats the backend describes.
 * Fixture: tests/fixtures/formats.json is GET /api/v1/formats of the current core; regenerate after
 * a change of the registry (from the repository root):
 *   .venv/bin/python -c "import json; from backend.ingest import describe_formats as d;
 *     print(json.dumps({'items': d()}, indent=1))" > frontend/tests/fixtures/formats.json
 */
import { readFileSync } from 'node:fs';
import { describe, expect, it } from 'vitest';
import type { JsonObject } from '../src/api/types';
import {
  buildDocument, findMetadata, type FormatDesc, guessFormat, guessRoles, initialState, inputOfDetail, parseRaw, rawOf,
  type MetaFormState, widgetOf,
} from '../src/lib/metaform';

const read = (rel: string) => readFileSync(new URL(rel, import.meta.url), 'utf8');
const FORMATS = (JSON.parse(read('./fixtures/formats.json')) as { items: FormatDesc[] }).items;
const EXAMPLE_TEXT = read('../../docs/examples/drive_0708.imulog.json');
const EXAMPLE = JSON.parse(EXAMPLE_TEXT) as JsonObject;
const byName = (n: string) => {
  const f = FORMATS.find((x) => x.name === n);
  if (!f) throw new Error(`format ${n} missing from the fixture`);
  return f;
};
const IMU = byName('imu-log');
const DAQ = byName('daq-run');
const DRIVE = ['LICENSE', 'PROVENANCE.md', 'gnss_1934.ubx.tag', 'gnss_1934_sf.pos', 'imu_1934.csv', 'imu_1934.csv.tag'];
const SAMPLE = ['calibration.json', 'daq.txt', 'rover1_cp.pos', 'rover1_pr.pos', 'rover2_cp.pos', 'rover2_pr.pos', 'truth.csv'];

/** Set one field's raw inputs, as typing into the form does. */
function typed(st: MetaFormState, name: string, raw: string[]): MetaFormState {
  const fs = st.fields[name];
  if (!fs) throw new Error(`no field ${name}`);
  return { ...st, fields: { ...st.fields, [name]: { ...fs, raw } } };
}

describe('metadata among the dropped files', () => {
  it('finds drive_0708.imulog.json by its format, not by its name', () => {
    const { found, notes } = findMetadata(FORMATS, [{ name: 'drive_0708.imulog.json', text: EXAMPLE_TEXT }]);
    expect(found?.format.name).toBe('imu-log');
    expect(found?.name).toBe('drive_0708.imulog.json');
    expect(found?.doc).toEqual(EXAMPLE);
    expect(notes).toEqual([]);
  });

  it('prefers the exact metadata file name and notes the others; other JSON is data', () => {
    const run = JSON.stringify({ format: DAQ.format, sample_rate_hz: 25 });
    const { found, notes } = findMetadata(FORMATS, [
      { name: 'calibration.json', text: '{"format": "calibration/1", "sensors": {}}' },
      { name: 'old.imulog.json', text: EXAMPLE_TEXT },
      { name: 'run.json', text: run },
    ]);
    expect(found?.name).toBe('run.json');
    expect(found?.format.name).toBe('daq-run');
    expect(notes).toHaveLength(1);
    expect(notes[0]).toContain('old.imulog.json');
    expect(findMetadata(FORMATS, [{ name: 'calibration.json', text: '{}' }]).found).toBeNull();
    const broken = findMetadata(FORMATS, [{ name: 'imulog.json', text: '{"format": ' }]);
    expect(broken.found).toBeNull();
    expect(broken.notes[0]).toContain('not valid JSON');
  });
});

describe('roles and formats from the file names', () => {
  it('the IMU log: CSV, .pos, and the tag of the IMU log (not the GNSS tag)', () => {
    expect(guessRoles(IMU, DRIVE)).toEqual({ imu_file: 'imu_1934.csv', pos_file: 'gnss_1934_sf.pos', tag_file: 'imu_1934.csv.tag' });
    expect(guessFormat(FORMATS, DRIVE)?.name).toBe('imu-log');
  });

  it('the DAQ run: antennas and solutions from the names', () => {
    expect(guessRoles(DAQ, SAMPLE)).toEqual({
      daq_file: 'daq.txt', calibration_file: 'calibration.json',
      'gps_files.carrier_phase.antenna_1': 'rover1_cp.pos', 'gps_files.carrier_phase.antenna_2': 'rover2_cp.pos',
      'gps_files.pseudorange.antenna_1': 'rover1_pr.pos', 'gps_files.pseudorange.antenna_2': 'rover2_pr.pos',
    });
    expect(guessFormat(FORMATS, SAMPLE)?.name).toBe('daq-run');
  });
});

describe('field widgets and raw inputs', () => {
  const field = (fmt: FormatDesc, n: string) => {
    const f = fmt.fields.find((x) => x.name === n);
    if (!f) throw new Error(`no field ${n}`);
    return f;
  };

  it('each schema type has a widget; unknown types are JSON', () => {
    expect(widgetOf(field(IMU, 'mounting_rpy_deg'))).toBe('rotations');
    expect(widgetOf(field(IMU, 'columns'))).toBe('columns');
    expect(widgetOf(field(IMU, 'residual_offset'))).toBe('number_or');
    expect(widgetOf(field(DAQ, 'daq_channels'))).toBe('json');
    expect(widgetOf({ name: 'x', type: 'polygon', description: '', required: false })).toBe('json');
  });

  it('raw inputs round-trip and unreadable inputs are named', () => {
    const rot = field(IMU, 'mounting_rpy_deg');
    const raw = rawOf(rot, 'rotations', [[180, 0, 180], [0, -6.79, 5.35]]);
    expect(raw).toEqual(['180', '0', '180', '0', '-6.79', '5.35']);
    expect(parseRaw(rot, 'rotations', raw ?? [])).toEqual({ ok: true, value: [[180, 0, 180], [0, -6.79, 5.35]] });
    expect(parseRaw(rot, 'rotations', ['1', '', '3'])).toEqual({ ok: false, problem: 'mounting_rpy_deg[0][1]: empty (give all 3 values)' });
    expect(parseRaw(rot, 'rotations', ['1', 'x', '3'])).toMatchObject({ ok: false, problem: expect.stringContaining('mounting_rpy_deg[0][1]: not a number') as unknown });
    const res = field(IMU, 'residual_offset');
    expect(parseRaw(res, 'number_or', ['estimate'])).toEqual({ ok: true, value: 'estimate' });
    expect(parseRaw(res, 'number_or', ['0.02'])).toEqual({ ok: true, value: 0.02 });
    expect(parseRaw(res, 'number_or', ['soon'])).toMatchObject({ ok: false });
    const cols = field(IMU, 'columns');
    expect(parseRaw(cols, 'columns', rawOf(cols, 'columns', EXAMPLE.columns) ?? [])).toEqual({ ok: true, value: EXAMPLE.columns });
    expect(parseRaw(cols, 'columns', ['0.5'])).toMatchObject({ ok: false, problem: expect.stringContaining('columns.tick_ms') as unknown });
    // a value the widget cannot show is not forced into it
    expect(rawOf(field(IMU, 'acc_unit'), 'choice', 'furlongs')).toBeNull();
  });
});

describe('the document built from the form', () => {
  const source = { name: 'drive_0708.imulog.json', doc: EXAMPLE };

  it('filled from the example and left alone: the example exactly', () => {
    const st = initialState(IMU, [...DRIVE, source.name], source);
    expect(st.roles).toEqual({ imu_file: 'imu_1934.csv', pos_file: 'gnss_1934_sf.pos', tag_file: 'imu_1934.csv.tag' });
    expect(st.fields.mounting_rpy_deg?.raw).toEqual(['180', '0', '180', '0', '-6.79', '5.35']);
    expect(st.fields.logger_delay_s?.raw).toEqual(['0.125']);
    const { doc, problems } = buildDocument(st);
    expect(problems).toEqual([]);
    expect(doc).toEqual(EXAMPLE);
  });

  it('keys the form does not show and values it cannot show are kept as written', () => {
    const odd = { ...EXAMPLE, acc_unit: 'furlongs', vehicle_id: 'van 2', notes: { by: 'logger 2' } } as JsonObject;
    const st = initialState(IMU, DRIVE, { name: 'imulog.json', doc: odd });
    expect(st.kept).toEqual(['vehicle_id', 'notes']);
    expect(st.fields.acc_unit?.widget).toBe('json'); // shown as written, not replaced by a choice
    const changed = typed(st, 'logger_delay_s', ['0.2']);
    const { doc, problems } = buildDocument(changed);
    expect(problems).toEqual([]);
    expect(doc).toEqual({ ...odd, logger_delay_s: 0.2 });
  });

  it('a changed input changes that key only; a cleared one removes it', () => {
    const st = initialState(IMU, DRIVE, source);
    const a = buildDocument(typed(typed(st, 'mounting_rpy_deg', ['180', '0', '180']), 'logger_delay_s', [''])).doc;
    expect(a.mounting_rpy_deg).toEqual([[180, 0, 180]]);
    expect('logger_delay_s' in a).toBe(false);
    expect({ ...a, mounting_rpy_deg: EXAMPLE.mounting_rpy_deg, logger_delay_s: EXAMPLE.logger_delay_s }).toEqual(EXAMPLE);
    const noTag = buildDocument({ ...st, roles: { ...st.roles, tag_file: '' } }).doc;
    expect('tag_file' in noTag).toBe(false);
  });

  it('without a dropped document: the format tag, the chosen files, what was typed; defaults left to the core', () => {
    const st = initialState(IMU, DRIVE, null);
    expect(st.fields.acc_unit?.raw).toEqual([String(IMU.fields.find((f) => f.name === 'acc_unit')?.choices?.indexOf('g'))]);
    const typedCols = typed(st, 'columns', ['6', '', '0', '1', '2', '3', '4', '5']);
    const { doc, problems } = buildDocument(typed(typedCols, 'logger_delay_s', ['0.125']));
    expect(problems).toEqual([]);
    expect(doc).toEqual({
      format: IMU.format, imu_file: 'imu_1934.csv', pos_file: 'gnss_1934_sf.pos', tag_file: 'imu_1934.csv.tag',
      columns: EXAMPLE.columns, logger_delay_s: 0.125,
    });
  });

  it('nested file keys (the DAQ run) are set and pruned by their dotted path', () => {
    const st = initialState(DAQ, SAMPLE, null);
    const roles = { ...st.roles, 'gps_files.pseudorange.antenna_1': '', 'gps_files.pseudorange.antenna_2': '' };
    const { doc } = buildDocument({ ...st, roles });
    expect(doc.gps_files).toEqual({ carrier_phase: { antenna_1: 'rover1_cp.pos', antenna_2: 'rover2_cp.pos' } });
    expect(doc.daq_file).toBe('daq.txt');
  });

  it('server messages go to the input they name', () => {
    expect(inputOfDetail(IMU, 'mounting_rpy_deg[1][2]')).toBe('mounting_rpy_deg');
    expect(inputOfDetail(IMU, 'columns.gz')).toBe('columns');
    expect(inputOfDetail(IMU, 'tag_file')).toBe('tag_file');
    expect(inputOfDetail(DAQ, 'gps_files.carrier_phase.antenna_2')).toBe('gps_files.carrier_phase.antenna_2');
    expect(inputOfDetail(IMU, 'nothing')).toBeNull();
    expect(inputOfDetail(IMU, null)).toBeNull();
  });
});

describe('a format the form has never seen', () => {
  // what a new module under fusion/formats/ would declare: no dashboard code for it
  const NEW: FormatDesc = {
    name: 'lidar-log', title: 'Lidar log', description: 'a made-up format', metadata_file: 'lidar.json', format: 'lidar-log/1',
    roles: [
      { key: 'scans.front', description: 'front scanner', required: true, extensions: ['.pcap'] },
      { key: 'scans.rear', description: 'rear scanner', required: false, extensions: ['.pcap'] },
      { key: 'gnss_file', description: 'GNSS', required: true, extensions: ['.nmea'] },
    ],
    fields: [
      { name: 'rate_hz', type: 'integer', description: 'scan rate', required: true, default: null, minimum: 1, maximum: 50, unit: 'Hz' },
      { name: 'origin', type: 'vector2', description: 'origin', required: false, default: [0, 0] },
      { name: 'mask', type: 'polygon', description: 'area', required: false, default: null },
      { name: 'mode', type: 'choice', description: 'mode', required: false, default: 1, choices: [1, 2, 'auto'] },
    ],
  };
  const names = ['front_lidar.pcap', 'rear_lidar.pcap', 'gnss.nmea', 'imu_1934.csv'];

  it('is found, guessed, shown and built like the registered ones', () => {
    expect(guessFormat([...FORMATS, NEW], names)?.name).toBe('lidar-log');
    const roles = guessRoles(NEW, names);
    expect(roles).toEqual({ 'scans.front': 'front_lidar.pcap', 'scans.rear': 'rear_lidar.pcap', gnss_file: 'gnss.nmea' });
    const st = initialState(NEW, names, null);
    expect(st.fields.origin?.widget).toBe('vector');
    expect(st.fields.origin?.raw).toEqual(['0', '0']);
    expect(st.fields.mask?.widget).toBe('json');
    let s2 = typed(st, 'rate_hz', ['10']);
    s2 = typed(s2, 'mask', ['[[0, 0], [1, 0], [1, 1]]']);
    s2 = typed(s2, 'mode', ['2']);
    const { doc, problems } = buildDocument(s2);
    expect(problems).toEqual([]);
    expect(doc).toEqual({
      format: 'lidar-log/1', scans: { front: 'front_lidar.pcap', rear: 'rear_lidar.pcap' }, gnss_file: 'gnss.nmea',
      rate_hz: 10, mask: [[0, 0], [1, 0], [1, 1]], mode: 'auto',
    });
    expect(buildDocument(typed(s2, 'rate_hz', ['2.5'])).problems).toEqual(['rate_hz: not a whole number: 2.5']);
    expect(buildDocument(typed(s2, 'mask', ['[[0, 0'])).problems[0]).toContain('mask: not valid JSON');
    const dropped = findMetadata([...FORMATS, NEW], [{ name: 'site3.lidar.json', text: JSON.stringify(doc) }]);
    expect(dropped.found?.format.name).toBe('lidar-log');
  });
});
