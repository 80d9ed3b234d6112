// The ndsmc live view: the viewer's Foxglove WebSocket channels, plotted with uPlot.
// The page connects to the viewer's WebSocket server (its port from config.json),
// subscribes the channels it plots and keeps the last MAX_POINTS stamps of each plot.
// A series is a field of a topic, or the difference of two fields at the same stamp
// (`diff`: the estimate errors). The change log and the controller's mode come on
// EVENTS_CHANNEL: the mode is shown, every event with a stamp is a dashed line with its
// label in each plot, and the last events are listed.
// window.ndsmcView holds what it received (the tests read it).
'use strict';

const MAX_POINTS = 2000;
const MAX_EVENTS = 200;
const EVENTS_CHANNEL = '/ndsmc/events';
const PLOTS = [
  {title: 'y = x1 and its estimate', series: [
    {label: 'y', topic: '/plant/state', field: 'x1', stroke: '#1f77b4'},
    {label: 'y estimate', topic: '/observer/estimate', field: 'x1hat', stroke: '#ff7f0e'}]},
  {title: 'plant input v', series: [
    {label: 'v', topic: '/controller/command', field: 'v', stroke: '#2ca02c'}]},
  {title: 'sliding variables', series: [
    {label: 's1', topic: '/controller/internals', field: 's1', stroke: '#d62728'},
    {label: 's2', topic: '/controller/internals', field: 's2', stroke: '#9467bd'}]},
  {title: 'estimate errors', series: [
    {label: 'x1 - x1hat', diff: [['/plant/state', 'x1'], ['/observer/estimate', 'x1hat']],
     stroke: '#8c564b'},
    {label: 'x2 - x2hat', diff: [['/plant/state', 'x2'], ['/observer/estimate', 'x2hat']],
     stroke: '#e377c2'}]},
];

// (topic, field) pairs a series reads: one, or the two of a difference.
function parts(s) {
  return s.diff ? s.diff : [[s.topic, s.field]];
}

const view = window.ndsmcView = {
  connected: false, channels: {}, received: 0, refused: 0,
  // plot index -> Map(t -> [value per series])
  rows: PLOTS.map(() => new Map()),
  // plot index -> Map(t -> [[part values] per series]) for the differences
  pending: PLOTS.map(() => new Map()),
  events: [], mode: null,
};

// uPlot plugin: a dashed line with its label at every event's stamp.
function eventMarks() {
  return {hooks: {draw: [(u) => {
    const ctx = u.ctx;
    ctx.save();
    ctx.strokeStyle = '#777';
    ctx.fillStyle = '#333';
    ctx.setLineDash([4, 4]);
    ctx.font = `${Math.round(10 * devicePixelRatio)}px sans-serif`;
    for (const ev of view.events) {
      if (ev.t === null || ev.t < u.scales.x.min || ev.t > u.scales.x.max) continue;
      const x = Math.round(u.valToPos(ev.t, 'x', true));
      ctx.beginPath();
      ctx.moveTo(x, u.bbox.top);
      ctx.lineTo(x, u.bbox.top + u.bbox.height);
      ctx.stroke();
      ctx.fillText(ev.label, x + 3, u.bbox.top + 12 * devicePixelRatio);
    }
    ctx.restore();
  }]}};
}

function makePlots() {
  const root = document.getElementById('plots');
  return PLOTS.map((p) => {
    const div = document.createElement('div');
    div.className = 'plot';
    root.appendChild(div);
    const opts = {
      title: p.title, width: Math.min(window.innerWidth - 40, 900), height: 220,
      scales: {x: {time: false}},
      axes: [{label: 't [s]'}, {}],
      series: [{label: 't'}].concat(p.series.map((s) => (
        {label: s.label, stroke: s.stroke, spanGaps: true}))),
      plugins: [eventMarks()],
    };
    return new uPlot(opts, [[], ...p.series.map(() => [])], div);
  });
}

function onEvent(m) {
  view.events.push(m);
  if (view.events.length > MAX_EVENTS) view.events.shift();
  if (typeof m.mode === 'string') {
    view.mode = m.mode;
    document.getElementById('mode').textContent = m.mode;
  }
  document.getElementById('events').textContent = view.events.slice(-10).map((e) =>
    `${e.t === null ? '-' : e.t.toFixed(3)} s  ${e.node}  ${e.kind}: ${e.label}`).join('\n');
}

function onMessage(topic, msg) {
  if (topic === EVENTS_CHANNEL) {
    onEvent(msg);
    return;
  }
  if (typeof msg.t !== 'number' || !isFinite(msg.t)) {
    view.refused += 1;
    return;
  }
  view.received += 1;
  PLOTS.forEach((p, i) => {
    p.series.forEach((s, j) => {
      parts(s).forEach(([tp, field], k) => {
        if (tp !== topic) return;
        const v = msg[field];
        if (typeof v !== 'number' || !isFinite(v)) {
          view.refused += 1;
          return;
        }
        let value = v;
        if (s.diff) {              // a difference: both parts of the stamp first
          const pend = view.pending[i];
          let got = pend.get(msg.t);
          if (got === undefined) {
            got = p.series.map(() => [null, null]);
            pend.set(msg.t, got);
          }
          got[j][k] = v;
          if (got[j][0] === null || got[j][1] === null) return;
          value = got[j][0] - got[j][1];
        }
        const rows = view.rows[i];
        let row = rows.get(msg.t);
        if (row === undefined) {
          row = p.series.map(() => null);
          rows.set(msg.t, row);
        }
        row[j] = value;
      });
    });
  });
}

function columns(i) {
  const rows = view.rows[i];
  const ts = Array.from(rows.keys()).sort((a, b) => a - b);
  for (const t of ts.slice(0, Math.max(0, ts.length - MAX_POINTS))) rows.delete(t);
  const pend = view.pending[i];
  const oldest = ts.length > MAX_POINTS ? ts[ts.length - MAX_POINTS] : -Infinity;
  for (const t of pend.keys()) if (t < oldest) pend.delete(t);
  const kept = ts.slice(-MAX_POINTS);
  const cols = [kept];
  PLOTS[i].series.forEach((s, j) => cols.push(kept.map((t) => rows.get(t)[j])));
  return cols;
}

function connect(plots, wsPort) {
  view.plots = plots;
  const ws = new WebSocket(`ws://${location.hostname}:${wsPort}`, ['foxglove.sdk.v1']);
  ws.binaryType = 'arraybuffer';
  const wanted = new Set(PLOTS.flatMap((p) => p.series.flatMap((s) => parts(s).map(
    ([tp]) => tp))).concat([EVENTS_CHANNEL]));
  const topicOfSub = new Map();
  let nextSub = 1;
  const decoder = new TextDecoder();
  ws.onopen = () => {
    view.connected = true;
    document.getElementById('conn').textContent = `connected to ws://${location.hostname}:${wsPort}`;
  };
  ws.onclose = () => {
    view.connected = false;
    document.getElementById('conn').textContent = 'disconnected; reload to reconnect';
  };
  ws.onmessage = (ev) => {
    if (typeof ev.data === 'string') {
      const m = JSON.parse(ev.data);
      if (m.op === 'advertise') {
        const subs = [];
        for (const ch of m.channels) {
          view.channels[ch.id] = ch.topic;
          if (!wanted.has(ch.topic)) continue;
          topicOfSub.set(nextSub, ch.topic);
          subs.push({id: nextSub, channelId: ch.id});
          nextSub += 1;
        }
        if (subs.length) ws.send(JSON.stringify({op: 'subscribe', subscriptions: subs}));
      }
      return;
    }
    const dv = new DataView(ev.data);
    if (dv.getUint8(0) !== 1) return;               // messageData
    const topic = topicOfSub.get(dv.getUint32(1, true));
    if (topic === undefined) return;
    onMessage(topic, JSON.parse(decoder.decode(new Uint8Array(ev.data, 13))));
  };
  setInterval(() => {
    plots.forEach((u, i) => u.setData(columns(i)));
    const counts = PLOTS.map((p, i) => `${p.title}: ${view.rows[i].size} stamps`);
    document.getElementById('status').textContent =
      `received ${view.received}, refused ${view.refused}\n${counts.join('\n')}`;
  }, 200);
}

fetch('config.json').then((r) => r.json()).then((cfg) => connect(makePlots(), cfg.ws_port));
