#!/usr/bin/env python3
"""Flowers torn off in a mission: phase, move kind, robot link, known to the scene.

usage: tear_forensics.py LOG OUTDIR  (LOG: stderr of `fiore -v run --out OUTDIR ...`; reads
OUTDIR/journal.sqlite and OUTDIR/report.json). See README.md, "Session 8"."""
import re, sys, json, sqlite3, collections
log, out = sys.argv[1], sys.argv[2]
phase = ''; plant = ''; label = ''; pending = []; tears = []; via_left = 0
movekind = re.compile(r'harvest: \[(\w*)\] trajectory of ([\d.]+) s \((\d+) points, joint deltas([^)]*)\) took ([\d.]+) s, t=([\d.]+)\.\.([\d.]+)(?: kind=(\w+))?')
for line in open(log, errors='replace'):
    m = re.search(r'harvest: phase \[(\w*)\]', line)
    if m: phase = m.group(1); continue
    m = re.search(r'mission: (\w+) .*"plant":"(\w+)"', line)
    if m: plant = m.group(2)
    m = re.search(r'harvest: (b\d+_p\d+#\d+)', line)
    if m: label = m.group(1)
    if 'harvest: via move of' in line: via_left = 2
    m = re.search(r'twin: flower torn off (\S+)', line)
    if m:
        pending.append({'flower': m.group(1), 'phase': phase, 'plant': plant, 'label': label}); continue
    m = movekind.search(line)
    if m:
        deltas0 = [float(x) for x in m.group(4).split()]
        V=[1.2,1.2,1.4,1.6,1.6,1.6]; A=[2.5,2.5,3.0,4.0,4.0,5.0]
        tt = max((d/v+v/a) if d >= v*v/a else 2*(d/a)**0.5 for d,v,a in zip(map(abs,deltas0),V,A)) if len(deltas0)==6 else 0
        ph = m.group(1)
        guess = 'line' if ph in ('approach','retreat','miss_retreat') else ('edge' if float(m.group(2)) < 1.08*tt + 0.05 else 'plan')
        k = m.group(8) or ('via' if via_left > 0 else guess)
        if via_left > 0: via_left -= 1
        deltas = [float(x) for x in m.group(4).split()]
        for p in pending:
            p.update(move_phase=m.group(1), t0=float(m.group(6)), t1=float(m.group(7)), kind=k,
                     deltas=deltas, dur=float(m.group(2)))
            tears.append(p)
        pending = []
for p in pending:
    p.update(move_phase=phase, t0=None, t1=None, kind='no_move', deltas=[]); tears.append(p)
db = sqlite3.connect(out + '/journal.sqlite')
rep = json.load(open(out + '/report.json'))
fl = {f['id']: f for f in rep['flowers'] if f.get('id')}
for p in tears:
    f = p['flower']
    rows = db.execute("select robot_link, first_time, max_force from contacts where object=? order by first_time", (f,)).fetchall()
    link = '?'
    if p['t0'] is not None:
        inr = [r for r in rows if p['t0'] - 0.05 <= r[1] <= p['t1'] + 0.05]
        if inr:
            nb = [r for r in inr if r[0] != 'base_link'] or inr
            link = min(nb, key=lambda r: r[1])[0]
        else:
            before = [r for r in rows if r[1] <= p['t1'] + 0.05]
            if before: link = before[-1][0] + '(earlier)'
    p['link'] = link
    info = fl.get(f, {})
    p['ripe'] = info.get('ripe'); p['type'] = info.get('type')
    p['perceived'] = bool(info.get('label'))
    p['own_plant'] = f.rsplit('_f', 1)[0] == p['plant']
    p['outcome'] = info.get('outcome'); p['reason'] = info.get('reason')
for p in tears:
    print(f"{p['flower']:12} ripe={str(p['ripe'])[0]} {p['type'] or '':6} at={p['plant']:7} own={str(p['own_plant'])[0]} phase={p['phase']:12} move={p.get('move_phase',''):12} kind={p['kind']:9} link={p['link']:28} perceived={str(p['perceived'])[0]} out={p['outcome']}:{p['reason']} d={p.get('dur',0):.2f}s t={p['t0']}")
C = collections.Counter
print('total', len(tears), 'ripe', sum(1 for p in tears if p['ripe']))
for key in ['phase', 'kind', 'link', 'own_plant', 'perceived', 'type']:
    print(key, C(str(p[key]) for p in tears).most_common())
print('phase x kind', C((p['phase'], p['kind']) for p in tears).most_common())
print('phase x own', C((p['phase'], p['own_plant']) for p in tears).most_common())
