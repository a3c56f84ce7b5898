"""Adds per-thread phase timers and barrier-wait histograms to a *copy* of the repository.

Not for committing: the timers cost a few clock reads per step. Used for
docs/dem/team-phases-2026-12-13.txt:

    cp -a . /tmp/timed && python3 scripts/dem/team_timers.py /tmp/timed
    cd /tmp/timed && cargo build --release -p sweep-dem --example bench_shear
    env X=1 target/release/examples/bench_shear 2 0.5      # balancing on
    env NOBAL=1 target/release/examples/bench_shear 2 0.5  # boundaries fixed at L/2

Each run prints, per thread, the milliseconds spent in unpack, pair loop, finish
(with the next step's drift of the mobile grains), pack (the next step's ghost
states, packed after finish), rebuild, and wall sums with the wall drift after the
step's barrier, the rebuild's parts, and the waits at each barrier (p50/p90/p99): `states` (a run's
first step only), `step` (the one barrier of every step), `migrants` and `ghosts`
(rebuilds).
"""
# Applies per-phase and per-barrier timing to a copy of the repo (not for committing).
import sys
root=sys.argv[1]
p=root+'/crates/dem/src/team.rs'
s=open(p).read()
s=s.replace("""    pub(crate) fn wait(&self) -> bool {
        if self.n == 1 {""","""    pub(crate) fn wait(&self) -> bool {
        let t0 = std::time::Instant::now();
        let r = self.wait_inner();
        let ns = t0.elapsed().as_nanos() as u64;
        WAITS.with(|w| w.borrow_mut().push(ns * 4 + SITE.with(|c| c.get())));
        r
    }
    fn wait_inner(&self) -> bool {
        if self.n == 1 {""")
s=s.replace("use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};","""use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
thread_local! { pub static SITE: std::cell::Cell<u64> = const { std::cell::Cell::new(0) }; }
thread_local! { pub static WAITS: std::cell::RefCell<Vec<u64>> = const { std::cell::RefCell::new(Vec::new()) }; }
thread_local! { pub static PH: std::cell::RefCell<[u64; 6]> = const { std::cell::RefCell::new([0; 6]) }; }
pub static PHALL: std::sync::Mutex<Vec<[u64; 6]>> = std::sync::Mutex::new(Vec::new());
pub static ALL: std::sync::Mutex<Vec<Vec<u64>>> = std::sync::Mutex::new(Vec::new());
pub fn collect(t: usize) { PH.with(|p| { let mut a = PHALL.lock().unwrap(); while a.len() <= t { a.push([0; 6]); } let mut p = p.borrow_mut(); for i in 0..6 { a[t][i] += p[i]; p[i] = 0; } }); WAITS.with(|w| { let mut a = ALL.lock().unwrap(); while a.len() <= t { a.push(Vec::new()); } a[t].extend(w.borrow_mut().drain(..)); }); }
pub fn dump_all() { for (t, p) in PHALL.lock().unwrap().iter().enumerate() { eprintln!("thread {t} phases ms: unpack {:.1} pairs {:.1} finish {:.1} pack {:.1} rebuild {:.1} wallsums+walldrift {:.1}", p[0] as f64*1e-6, p[1] as f64*1e-6, p[2] as f64*1e-6, p[3] as f64*1e-6, p[4] as f64*1e-6, p[5] as f64*1e-6); } let a = ALL.lock().unwrap(); for (t, v) in a.iter().enumerate() { for site in 0..4u64 { let w: Vec<u64> = v.iter().filter(|&&x| x % 4 == site).map(|&x| x / 4).collect(); dump_waits(&format!("thread {t} barrier {}", ["states","step","migrants","ghosts"][site as usize]), w); } } }
pub fn dump_waits(tag: &str, v: Vec<u64>) {
        if v.is_empty() { return; }
        let n = v.len();
        let tot: u64 = v.iter().sum();
        let mut s = v.clone(); s.sort();
        let q = |f: f64| s[((n as f64 - 1.0) * f) as usize];
        eprintln!("{tag}: waits n={n} total={:.1}ms p50={}ns p90={}ns p99={}ns", tot as f64*1e-6, q(0.5), q(0.9), q(0.99));
}""")
open(p,'w').write(s)
p=root+'/crates/dem/src/engine.rs'
s=open(p).read()
def rep(old,new):
    global s
    assert old in s, old
    s=s.replace(old,new)
rep("""                ctx.member(&mut mine, &mut st, phase)
            }));""","""                ctx.member(&mut mine, &mut st, phase)
            }));
            crate::team::collect(t);""")
for name,site in [("sync_migrants",2),("sync_ghosts",3)]:
    old=f"    fn {name}(&self, mine: &[(usize, &mut Domain)], pace: &mut Pace) -> bool {{\n"
    rep(old, old+f"        crate::team::SITE.with(|c| c.set({site}));\n")
for name,site in [("sync_states",0),("sync_step",1)]:
    old=f"    fn {name}("
    i=s.index(old); j=s.index(") -> bool {\n", i)+len(") -> bool {\n")
    s=s[:j]+f"        crate::team::SITE.with(|c| c.set({site}));\n"+s[j:]
rep("        st.slabs.rebalance(&busy);\n","        if std::env::var_os(\"NOBAL\").is_none() { st.slabs.rebalance(&busy); }\n")
rep("""            if unpack {
                d.unpack(*k, self.outboxes, par, st.states_full(), c.dt, rv);
            }
            d.pair_forces(""","""            let t0 = std::time::Instant::now();
            if unpack {
                d.unpack(*k, self.outboxes, par, st.states_full(), c.dt, rv);
            }
            let t1 = std::time::Instant::now();
            d.pair_forces(""")
rep("""            let (walls, m_mobile) = d.finish(FinishStep {""","""            let t2 = std::time::Instant::now();
            let (walls, m_mobile) = d.finish(FinishStep {""")
rep("""                drift_next,
            });""","""                drift_next,
            });
            let t3 = std::time::Instant::now();
            crate::team::PH.with(|p| { let mut p = p.borrow_mut(); p[0] += (t1-t0).as_nanos() as u64; p[1] += (t2-t1).as_nanos() as u64; p[2] += (t3-t2).as_nanos() as u64; });""")
rep("""                let m = max_plain(m_mobile, d.frozen_disp2(ref_strain, z0));""","""                let t0 = std::time::Instant::now();
                let m = max_plain(m_mobile, d.frozen_disp2(ref_strain, z0));""")
rep("""                self.busy[*k][next].store(pace.busy_ns().to_bits(), Ordering::Relaxed);
            }""","""                self.busy[*k][next].store(pace.busy_ns().to_bits(), Ordering::Relaxed);
                crate::team::PH.with(|p| p.borrow_mut()[3] += t0.elapsed().as_nanos() as u64);
            }""")
rep("""                if !self.rebuild(mine, st, &mut pace) {
                    return;
                }
            }""","""                let t0 = std::time::Instant::now();
                if !self.rebuild(mine, st, &mut pace) {
                    return;
                }
                crate::team::PH.with(|p| p.borrow_mut()[4] += t0.elapsed().as_nanos() as u64);
            }""")
rep("""            self.wall_sums(st);
            half_kick(&mut st.rigid, st.rigid_force, dt);""","""            let tw = std::time::Instant::now();
            self.wall_sums(st);
            half_kick(&mut st.rigid, st.rigid_force, dt);""")
rep("""                for (_, d) in mine.iter_mut() {
                    d.drift_walls(dt, rv);
                }
            }""","""                for (_, d) in mine.iter_mut() {
                    d.drift_walls(dt, rv);
                }
            }
            crate::team::PH.with(|p| p.borrow_mut()[5] += tw.elapsed().as_nanos() as u64);""")
open(p,'w').write(s)
p=root+'/crates/dem/src/lib.rs'
s=open(p).read()
s=s.replace("mod team;","pub mod team;")
open(p,'w').write(s)
p=root+'/crates/dem/examples/bench_shear.rs'
s=open(p).read()
s=s.replace("    let t1 = Instant::now();\n","    sweep_dem::team::ALL.lock().unwrap().clear();\n    sweep_dem::team::PHALL.lock().unwrap().clear();\n    let t1 = Instant::now();\n",1)
i=s.rindex("}")
s=s[:i]+"    sweep_dem::team::dump_all();\n}\n"
open(p,'w').write(s)

# The rebuild split into its parts (per thread, ms): history + emigration, the migrants'
# meeting, immigration + history sort, spatial sort, ghost selection, the ghosts' meeting,
# ghost reception, build_pairs, choose_wanted (docs/dem.md, tenth session's table).
p=root+'/crates/dem/src/team.rs'
s=open(p).read()
s=s.replace("pub static PHALL:","""thread_local! { pub static RB: std::cell::RefCell<[u64; 10]> = const { std::cell::RefCell::new([0; 10]) }; }
pub static RBALL: std::sync::Mutex<Vec<[u64; 10]>> = std::sync::Mutex::new(Vec::new());
pub fn rb(k: usize, t: std::time::Instant) -> std::time::Instant { let n = std::time::Instant::now(); RB.with(|r| r.borrow_mut()[k] += (n - t).as_nanos() as u64); n }
pub static PHALL:""",1)
s=s.replace("pub fn collect(t: usize) {","pub fn collect(t: usize) { RB.with(|p| { let mut a = RBALL.lock().unwrap(); while a.len() <= t { a.push([0; 10]); } let mut p = p.borrow_mut(); for i in 0..10 { a[t][i] += p[i]; p[i] = 0; } });",1)
s=s.replace("pub fn dump_all() {","pub fn dump_all() { for (t, p) in RBALL.lock().unwrap().iter().enumerate() { eprintln!(\"thread {t} rebuild ms: hist+emigrate {:.1} wait_mig {:.1} immigrate+sorthist {:.1} spatial_sort {:.1} select_ghosts {:.1} wait_gh {:.1} receive {:.1} build_pairs {:.1} wanted {:.1}\", p[0] as f64*1e-6, p[1] as f64*1e-6, p[2] as f64*1e-6, p[3] as f64*1e-6, p[4] as f64*1e-6, p[5] as f64*1e-6, p[6] as f64*1e-6, p[7] as f64*1e-6, p[8] as f64*1e-6); }",1)
open(p,'w').write(s)
p=root+'/crates/dem/src/engine.rs'
s=open(p).read()
rep("""        for (k, d) in mine.iter_mut() {
            (d.x0, d.x1) = st.slabs.range(*k);""","""        let tq = std::time::Instant::now();
        for (k, d) in mine.iter_mut() {
            (d.x0, d.x1) = st.slabs.range(*k);""")
rep("""        if !self.sync_migrants(mine, pace) {
            return false;
        }""","""        let tq = crate::team::rb(0, tq);
        if !self.sync_migrants(mine, pace) {
            return false;
        }
        let mut tq = crate::team::rb(1, tq);""")
rep("""            d.sort_history();
            d.spatial_sort(geom);
            d.select_ghosts(*k, geom, &st.slabs, &self.outboxes[*k]);""","""            d.sort_history();
            tq = crate::team::rb(2, tq);
            d.spatial_sort(geom);
            tq = crate::team::rb(3, tq);
            d.select_ghosts(*k, geom, &st.slabs, &self.outboxes[*k]);
            tq = crate::team::rb(4, tq);""")
rep("""        if !self.sync_ghosts(mine, pace) {
            return false;
        }""","""        if !self.sync_ghosts(mine, pace) {
            return false;
        }
        let mut tq = crate::team::rb(5, tq);""")
rep("""            d.receive_ghosts(*k, self.outboxes);
            d.build_pairs(geom);
            d.choose_wanted(self.outboxes.len());
            self.outboxes[*k].write_wants().clone_from(&d.wants);""","""            d.receive_ghosts(*k, self.outboxes);
            tq = crate::team::rb(6, tq);
            d.build_pairs(geom);
            tq = crate::team::rb(7, tq);
            d.choose_wanted(self.outboxes.len());
            self.outboxes[*k].write_wants().clone_from(&d.wants);
            tq = crate::team::rb(8, tq);""")
open(p,'w').write(s)
p=root+'/crates/dem/examples/bench_shear.rs'
s=open(p).read()
s=s.replace("    sweep_dem::team::PHALL.lock().unwrap().clear();\n","    sweep_dem::team::PHALL.lock().unwrap().clear();\n    sweep_dem::team::RBALL.lock().unwrap().clear();\n",1)
open(p,'w').write(s)
