// The ndsmc live view: the viewer's Foxglove WebSocket channels, plotted with uPlot.
// The page connects to the viewer's WebSocket server (its port from config.json),
// subscribes the channels it plots and keeps the last MAX_POINTS stamps of each plot.
// window.ndsmcView holds what it received (the tests read it).
'use strict';

const MAX_POINTS = 2000;
const PLOTS = [
  {title: 'y = x1 and its estimate', series: [
    {label: 'y', topic: '/plant/state', field: 'x1', stroke: '#1f77b4'},
    {label: 'y estimate', topic: '/observer/estimate', field: 'x1hat', stroke: '#ff7f0e'}]},
  {title: 'plant input v', series: [
    {label: 'v', topic: '/controller/command', field: 'v', stroke: '#2ca02c'}]},
  {title: 'sliding variables', series: [
    {label: 's1', topic: '/controller/internals', field: 's1', stroke: '#d62728'},
    {label: 's2', topic: '/controller/internals', field: 's2', stroke: '#9467bd'}]},
];

const view = window.ndsmcView = {
  connected: false, channels: {}, received: 0, refused: 0,
  // plot index -> Map(t -> [value per series])
  rows: PLOTS.map(() => new Map()),
};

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
    };
    return new uPlot(opts, [[], ...p.series.map(() => [])], div);
  });
}

function onMessage(topic, msg) {
  if (typeof msg.t !== 'number' || !isFinite(msg.t)) {
    view.refused += 1;
    return;
  }
  view.received += 1;
  PLOTS.forEach((p, i) => {
    p.series.forEach((s, j) => {
      if (s.topic !== topic) return;
      const v = msg[s.field];
      if (typeof v !== 'number' || !isFinite(v)) {
        view.refused += 1;
        return;
      }
      const rows = view.rows[i];
      let row = rows.get(msg.t);
      if (row === undefined) {
        row = p.series.map(() => null);
        rows.set(msg.t, row);
      }
      row[j] = v;
    });
  });
}

function columns(i) {
  const rows = view.rows[i];
  const ts = Array.from(rows.keys()).sort((a, b) => a - b);
  for (const t of ts.slice(0, Math.max(0, ts.length - MAX_POINTS))) rows.delete(t);
  const kept = ts.slice(-MAX_POINTS);
  const cols = [kept];
  PLOTS[i].series.forEach((s, j) => cols.push(kept.map((t) => rows.get(t)[j])));
  return cols;
}

function connect(plots, wsPort) {
  view.plots = plots;
  const ws = new WebSocket(`ws://${location.hostname}:${wsPort}`, ['foxglove.sdk.v1']);
  ws.binaryType = 'arraybuffer';
  const wanted = new Set(PLOTS.flatMap((p) => p.series.map((s) => s.topic)));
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
