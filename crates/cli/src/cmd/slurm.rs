//! `sweep submit GRID --slurm PROFILE [--dry-run]`: render the pilot-allocation sbatch file of
//! `deploy/slurm/pilot.sbatch.in` from a grid and a cluster profile, and run `sbatch` on it.
//!
//! A profile is `default` (built in) or a file (`.yaml`/`.yml` or `.toml`) of flat keys:
//!
//! ```yaml
//! partition: compute        # --partition (cluster default when absent)
//! account: proj123          # --account
//! qos: normal               # --qos
//! constraint: skylake       # --constraint
//! nodes: 2                  # --nodes (1)
//! ntasks_per_node: 32       # tasks per node: workers or MPI ranks (16)
//! cpus_per_task: 1          # --cpus-per-task (the grid's dem.threads when it has dem, else 1)
//! mem_per_cpu: 2G           # --mem-per-cpu
//! time: "12:00:00"          # --time: MM, HH:MM:SS or D-HH:MM:SS (01:00:00)
//! signal_seconds: 300       # --signal=B:USR1@T: seconds before the walltime to drain (300)
//! mode: workers             # workers (coordinator + srun sweep worker) or mpi (srun sweep mpi)
//! srun_mpi: pmix            # srun --mpi= value in mpi mode (pmix)
//! port: 50051               # coordinator port on the first node
//! binary: /opt/sweep/bin/sweep   # the sweep binary on the compute nodes (sweep)
//! modules: [gcc/12, openmpi/4.1] # `module load` before anything runs
//! setup: ["source ~/venv/bin/activate"]  # shell lines run after the modules
//! sbatch: ["--mail-type=END"]  # extra #SBATCH options, verbatim
//! ```
//!
//! The same keys with `=` make a TOML profile. Unknown keys are refused with the list of keys.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};

/// The template, kept in `deploy/slurm/` where cluster users read it.
const TEMPLATE: &str = include_str!("../../../../deploy/slurm/pilot.sbatch.in");

/// How the allocation runs its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Coordinator on the first node, `srun sweep worker` on every task.
    Workers,
    /// `srun --mpi=… sweep mpi`.
    Mpi,
}

/// A cluster profile.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    /// The profile's name (`default` or the file).
    pub name: String,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--qos`.
    pub qos: Option<String>,
    /// `--constraint`.
    pub constraint: Option<String>,
    /// `--nodes`.
    pub nodes: u32,
    /// `--ntasks-per-node`.
    pub ntasks_per_node: u32,
    /// `--cpus-per-task`; `None` means the grid's DEM threads, or 1.
    pub cpus_per_task: Option<u32>,
    /// `--mem-per-cpu`.
    pub mem_per_cpu: Option<String>,
    /// `--time`, as given (validated).
    pub time: String,
    /// Seconds before the walltime at which SLURM sends SIGUSR1.
    pub signal_seconds: u32,
    /// Workers or MPI.
    pub mode: Mode,
    /// `srun --mpi=` value.
    pub srun_mpi: String,
    /// Coordinator port.
    pub port: u16,
    /// The sweep binary on the nodes.
    pub binary: String,
    /// Modules to load.
    pub modules: Vec<String>,
    /// Shell lines run after the modules.
    pub setup: Vec<String>,
    /// Extra `#SBATCH` options.
    pub sbatch: Vec<String>,
}

impl Profile {
    /// The built-in profile `default`: one node, 16 tasks, one hour, workers mode.
    pub fn builtin_default() -> Profile {
        Profile {
            name: "default".into(),
            partition: None,
            account: None,
            qos: None,
            constraint: None,
            nodes: 1,
            ntasks_per_node: 16,
            cpus_per_task: None,
            mem_per_cpu: None,
            time: "01:00:00".into(),
            signal_seconds: 300,
            mode: Mode::Workers,
            srun_mpi: "pmix".into(),
            port: 50051,
            binary: "sweep".into(),
            modules: Vec::new(),
            setup: Vec::new(),
            sbatch: Vec::new(),
        }
    }

    /// `default`, or a profile file.
    pub fn load(spec: &str) -> anyhow::Result<Profile> {
        if spec == "default" {
            return Ok(Profile::builtin_default());
        }
        let path = Path::new(spec);
        let text = std::fs::read_to_string(path).with_context(|| {
            format!("cluster profile {spec}: cannot read (the built-in profile is `default`)")
        })?;
        Profile::parse(&text, spec)
    }

    /// Parses a flat YAML or TOML profile; `file` labels errors.
    pub fn parse(text: &str, file: &str) -> anyhow::Result<Profile> {
        let mut p = Profile::builtin_default();
        p.name = file.to_string();
        for entry in parse_flat(text, file)? {
            let at = format!("{file}:{}: `{}`", entry.line, entry.key);
            match entry.key.as_str() {
                "partition" => p.partition = Some(entry.value.scalar(&at)?),
                "account" => p.account = Some(entry.value.scalar(&at)?),
                "qos" => p.qos = Some(entry.value.scalar(&at)?),
                "constraint" => p.constraint = Some(entry.value.scalar(&at)?),
                "mem_per_cpu" => p.mem_per_cpu = Some(entry.value.scalar(&at)?),
                "nodes" => p.nodes = entry.value.positive(&at)?,
                "ntasks_per_node" => p.ntasks_per_node = entry.value.positive(&at)?,
                "cpus_per_task" => p.cpus_per_task = Some(entry.value.positive(&at)?),
                "time" => p.time = entry.value.scalar(&at)?,
                "signal_seconds" => p.signal_seconds = entry.value.positive(&at)?,
                "mode" => {
                    p.mode = match entry.value.scalar(&at)?.as_str() {
                        "workers" => Mode::Workers,
                        "mpi" => Mode::Mpi,
                        other => bail!("{at}: mode `{other}` is neither `workers` nor `mpi`"),
                    }
                }
                "srun_mpi" => p.srun_mpi = entry.value.scalar(&at)?,
                "port" => {
                    let v: u32 = entry.value.positive(&at)?;
                    p.port = u16::try_from(v)
                        .map_err(|_| anyhow::anyhow!("{at}: port {v} is above 65535"))?;
                }
                "binary" => p.binary = entry.value.scalar(&at)?,
                "modules" => p.modules = entry.value.list()?,
                "setup" => p.setup = entry.value.list()?,
                "sbatch" => p.sbatch = entry.value.list()?,
                other => bail!(
                    "{file}:{}: unknown profile key `{other}` (expected one of: {})",
                    entry.line,
                    KEYS.join(", ")
                ),
            }
        }
        p.validate(file)?;
        Ok(p)
    }

    fn validate(&self, file: &str) -> anyhow::Result<()> {
        parse_walltime(&self.time).map_err(|e| anyhow::anyhow!("{file}: `time`: {e}"))?;
        let directive_fields = [
            ("partition", &self.partition),
            ("account", &self.account),
            ("qos", &self.qos),
            ("constraint", &self.constraint),
            ("mem_per_cpu", &self.mem_per_cpu),
        ];
        for (k, v) in directive_fields {
            if let Some(v) = v {
                check_directive_value(v).map_err(|e| anyhow::anyhow!("{file}: `{k}`: {e}"))?;
            }
        }
        check_directive_value(&self.srun_mpi)
            .map_err(|e| anyhow::anyhow!("{file}: `srun_mpi`: {e}"))?;
        for m in &self.modules {
            check_directive_value(m).map_err(|e| anyhow::anyhow!("{file}: `modules`: {e}"))?;
        }
        for s in &self.sbatch {
            if !s.starts_with("--") || s.contains(char::is_whitespace) {
                bail!("{file}: `sbatch`: `{s}` is not one `--option[=value]` without spaces");
            }
        }
        for s in &self.setup {
            if s.contains('\n') {
                bail!("{file}: `setup`: one shell line per entry");
            }
        }
        if self.binary.is_empty() || self.binary.contains('\n') {
            bail!("{file}: `binary` must be a path");
        }
        let wall = parse_walltime(&self.time).unwrap_or(u64::MAX);
        if u64::from(self.signal_seconds) >= wall {
            bail!(
                "{file}: `signal_seconds` ({}) must be shorter than the walltime `time` ({} = {wall} s)",
                self.signal_seconds,
                self.time
            );
        }
        Ok(())
    }
}

const KEYS: [&str; 17] = [
    "partition",
    "account",
    "qos",
    "constraint",
    "nodes",
    "ntasks_per_node",
    "cpus_per_task",
    "mem_per_cpu",
    "time",
    "signal_seconds",
    "mode",
    "srun_mpi",
    "port",
    "binary",
    "modules",
    "setup",
    "sbatch",
];

/// SLURM's walltime formats → seconds: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`.
fn parse_walltime(s: &str) -> Result<u64, String> {
    let bad = || format!("`{s}` is not a SLURM time (MM, HH:MM:SS or D-HH:MM:SS)");
    let num = |x: &str| -> Result<u64, String> {
        if x.is_empty() || !x.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        x.parse::<u64>().map_err(|_| bad())
    };
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (Some(num(d)?), r),
        None => (None, s),
    };
    let parts: Vec<u64> = rest.split(':').map(num).collect::<Result<_, _>>()?;
    let secs = match (days, parts.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(d), [h]) => d * 86400 + h * 3600,
        (Some(d), [h, m]) => d * 86400 + h * 3600 + m * 60,
        (Some(d), [h, m, s]) => d * 86400 + h * 3600 + m * 60 + s,
        _ => return Err(bad()),
    };
    if secs == 0 {
        return Err(format!("`{s}` is a zero walltime"));
    }
    Ok(secs)
}

/// Values that go on `#SBATCH` lines and `module load` cannot be quoted there: refuse anything
/// but a conservative character set rather than write a broken or injected directive.
fn check_directive_value(v: &str) -> Result<(), String> {
    if v.is_empty() {
        return Err("empty value".into());
    }
    match v
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || "_.,:=+@/%-".contains(*c)))
    {
        Some(c) => Err(format!(
            "`{v}` contains `{c}` (allowed: letters, digits and _.,:=+@/%-)"
        )),
        None => Ok(()),
    }
}

/// A flat profile value.
#[derive(Debug)]
enum Value {
    Scalar(String),
    List(Vec<String>),
}

impl Value {
    fn scalar(&self, at: &str) -> anyhow::Result<String> {
        match self {
            Value::Scalar(s) => Ok(s.clone()),
            Value::List(_) => bail!("{at}: expected a single value, found a list"),
        }
    }
    fn list(&self) -> anyhow::Result<Vec<String>> {
        Ok(match self {
            Value::List(v) => v.clone(),
            Value::Scalar(s) if s.is_empty() => Vec::new(),
            Value::Scalar(s) => vec![s.clone()],
        })
    }
    fn positive(&self, at: &str) -> anyhow::Result<u32> {
        let s = self.scalar(at)?;
        match s.parse::<u32>() {
            Ok(v) if v > 0 => Ok(v),
            _ => bail!("{at}: expected a positive integer, found `{s}`"),
        }
    }
}

#[derive(Debug)]
struct Entry {
    line: usize,
    key: String,
    value: Value,
}

/// Strip a trailing `# comment` outside quotes.
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '#') if i == 0 || line[..i].ends_with(char::is_whitespace) => return &line[..i],
            _ => {}
        }
    }
    line
}

/// Unquote a scalar (`"a"`, `'a'` or bare).
fn unquote(s: &str, at: &str) -> anyhow::Result<String> {
    let s = s.trim();
    for q in ['"', '\''] {
        if let Some(rest) = s.strip_prefix(q) {
            return match rest.strip_suffix(q) {
                Some(inner) if !inner.contains(q) => Ok(inner.to_string()),
                _ => bail!("{at}: unbalanced quotes in `{s}`"),
            };
        }
    }
    Ok(s.to_string())
}

/// Split an inline list `[a, "b, c", d]` at top-level commas.
fn split_list(inner: &str, at: &str) -> anyhow::Result<Vec<String>> {
    let mut items = Vec::new();
    let mut cur = String::new();
    let mut quote: Option<char> = None;
    for c in inner.chars() {
        match (quote, c) {
            (None, '"' | '\'') => {
                quote = Some(c);
                cur.push(c);
            }
            (Some(q), _) if c == q => {
                quote = None;
                cur.push(c);
            }
            (None, ',') => {
                items.push(std::mem::take(&mut cur));
            }
            _ => cur.push(c),
        }
    }
    if quote.is_some() {
        bail!("{at}: unbalanced quotes in list");
    }
    items.push(cur);
    let items: Vec<&String> = items.iter().collect();
    let n = items.len();
    items
        .into_iter()
        .enumerate()
        .filter(|(i, s)| !(s.trim().is_empty() && (*i == n - 1 || n == 1)))
        .map(|(_, s)| unquote(s, at))
        .collect()
}

/// Flat `key: value` (YAML) or `key = value` (TOML) lines; lists inline (`[a, b]`) or as YAML
/// block items (`- a`) under an empty `key:`.
fn parse_flat(text: &str, file: &str) -> anyhow::Result<Vec<Entry>> {
    let mut out: Vec<Entry> = Vec::new();
    let mut open_list: Option<usize> = None; // index in `out` of a `key:` awaiting `- items`
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = strip_comment(raw).trim_end();
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed == "---" {
            continue;
        }
        let at = format!("{file}:{line_no}");
        if let Some(item) =
            trimmed
                .strip_prefix("- ")
                .or(if trimmed == "-" { Some("") } else { None })
        {
            let Some(idx) = open_list else {
                bail!("{at}: list item outside a list key");
            };
            let v = unquote(item, &at)?;
            match &mut out[idx].value {
                Value::List(l) => l.push(v),
                Value::Scalar(_) => out[idx].value = Value::List(vec![v]),
            }
            continue;
        }
        if line.starts_with(char::is_whitespace) {
            bail!("{at}: nested mappings are not part of a profile (keys are flat)");
        }
        let (key, value) = match (trimmed.find(':'), trimmed.find('=')) {
            (Some(c), Some(e)) if e < c => (&trimmed[..e], &trimmed[e + 1..]),
            (Some(c), _) => (&trimmed[..c], &trimmed[c + 1..]),
            (None, Some(e)) => (&trimmed[..e], &trimmed[e + 1..]),
            (None, None) => bail!("{at}: expected `key: value` or `key = value`"),
        };
        let key = key.trim().to_string();
        if key.is_empty() || !key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
            bail!("{at}: `{key}` is not a profile key");
        }
        if out.iter().any(|e| e.key == key) {
            bail!("{at}: key `{key}` given twice");
        }
        let at_key = format!("{at}: `{key}`");
        let v = value.trim();
        let value = if let Some(inner) = v.strip_prefix('[') {
            let inner = inner.strip_suffix(']').ok_or_else(|| {
                anyhow::anyhow!("{at_key}: list not closed with `]` on the same line")
            })?;
            Value::List(split_list(inner, &at_key)?)
        } else {
            Value::Scalar(unquote(v, &at_key)?)
        };
        open_list = if v.is_empty() { Some(out.len()) } else { None };
        out.push(Entry {
            line: line_no,
            key,
            value,
        });
    }
    Ok(out)
}

/// Single-quote for the shell.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What the sbatch file is rendered from.
#[derive(Clone, Debug)]
pub struct Job {
    /// Grid name.
    pub name: String,
    /// Absolute path of the grid file.
    pub grid: PathBuf,
    /// Absolute results directory.
    pub out: PathBuf,
    /// Points in the grid.
    pub points: u64,
    /// Threads per DEM point when the grid has `dem`.
    pub dem_threads: Option<usize>,
}

/// Render the pilot sbatch file.
pub fn render(job: &Job, profile: &Profile) -> anyhow::Result<String> {
    let name: String = job
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "_.-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    let cpus = profile
        .cpus_per_task
        .unwrap_or_else(|| job.dem_threads.map(|t| t.max(1) as u32).unwrap_or(1));
    let mut sb = vec![
        format!("#SBATCH --job-name=sweep-{name}"),
        format!("#SBATCH --nodes={}", profile.nodes),
        format!("#SBATCH --ntasks-per-node={}", profile.ntasks_per_node),
        format!("#SBATCH --cpus-per-task={cpus}"),
        format!("#SBATCH --time={}", profile.time),
        // B: the signal goes to the batch shell, which forwards it to the step (see template).
        format!("#SBATCH --signal=B:USR1@{}", profile.signal_seconds),
        "#SBATCH --requeue".to_string(),
        "#SBATCH --open-mode=append".to_string(),
        format!("#SBATCH --output=sweep-{name}-%j.out"),
    ];
    for (k, v) in [
        ("partition", &profile.partition),
        ("account", &profile.account),
        ("qos", &profile.qos),
        ("constraint", &profile.constraint),
        ("mem-per-cpu", &profile.mem_per_cpu),
    ] {
        if let Some(v) = v {
            sb.push(format!("#SBATCH --{k}={v}"));
        }
    }
    for extra in &profile.sbatch {
        sb.push(format!("#SBATCH {extra}"));
    }
    let mut setup = Vec::new();
    if !profile.modules.is_empty() {
        setup.push(format!("module load {}", profile.modules.join(" ")));
    }
    setup.extend(profile.setup.iter().cloned());
    if setup.is_empty() {
        setup.push(":".into());
    }
    let path_str = |p: &Path| -> anyhow::Result<String> {
        let s = p
            .to_str()
            .with_context(|| format!("path {} is not UTF-8", p.display()))?;
        if s.contains('\n') {
            bail!("path {s:?} contains a newline");
        }
        Ok(sh_quote(s))
    };
    // Leave a margin of the drain budget for the requeue itself.
    let drain = profile.signal_seconds.saturating_sub(30).max(10);
    let subs: [(&str, String); 12] = [
        ("@@NAME@@", name.clone()),
        ("@@POINTS@@", job.points.to_string()),
        ("@@PROFILE@@", profile.name.replace('\n', " ")),
        ("@@SBATCH@@", sb.join("\n")),
        ("@@BINARY@@", sh_quote(&profile.binary)),
        ("@@GRID@@", path_str(&job.grid)?),
        ("@@OUT@@", path_str(&job.out)?),
        (
            "@@MODE@@",
            if profile.mode == Mode::Mpi {
                "mpi".into()
            } else {
                "workers".into()
            },
        ),
        ("@@PORT@@", profile.port.to_string()),
        ("@@SRUN_MPI@@", sh_quote(&profile.srun_mpi)),
        ("@@DRAIN_SECONDS@@", drain.to_string()),
        ("@@SETUP@@", setup.join("\n")),
    ];
    let mut s = TEMPLATE.to_string();
    for (k, v) in &subs {
        s = s.replace(k, v);
    }
    if let Some(pos) = s.find("@@") {
        bail!(
            "internal: unrendered placeholder near `{}`",
            &s[pos..(pos + 30).min(s.len())]
        );
    }
    Ok(s)
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    if p.is_absolute() {
        Ok(p.to_path_buf())
    } else {
        Ok(std::env::current_dir()
            .context("current directory")?
            .join(p))
    }
}

fn find_on_path(exe: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(exe))
        .find(|p| p.is_file())
}

/// `sweep submit GRID --slurm PROFILE [--dry-run] [--out DIR]`: render the sbatch file; with
/// `dry_run` print it, otherwise write it beside the grid's results (`sweep-NAME.sbatch` in the
/// working directory) and run `sbatch` on it.
pub fn submit(
    grid_path: &Path,
    profile: &str,
    dry_run: bool,
    out: Option<&Path>,
) -> anyhow::Result<ExitCode> {
    let grid = sweep_grid::Grid::from_file(grid_path)?;
    let profile = Profile::load(profile)?;
    let out = match (out, &grid.output) {
        (Some(o), _) => o.to_path_buf(),
        (None, Some(o)) => o.clone(),
        (None, None) => bail!(
            "{}: the grid has no `output` and no --out was given",
            grid_path.display()
        ),
    };
    let job = Job {
        name: grid.name.clone(),
        grid: absolute(grid_path)?,
        out: absolute(&out)?,
        points: grid.len(),
        dem_threads: grid.dem.as_ref().map(|d| d.threads),
    };
    let script = render(&job, &profile)?;
    if dry_run {
        print!("{script}");
        return Ok(ExitCode::SUCCESS);
    }
    let file = PathBuf::from(format!(
        "sweep-{}.sbatch",
        job.name.replace(
            |c: char| !c.is_ascii_alphanumeric() && c != '-' && c != '_',
            "_"
        )
    ));
    std::fs::write(&file, &script).with_context(|| format!("writing {}", file.display()))?;
    let Some(sbatch) = find_on_path("sbatch") else {
        bail!(
            "sbatch is not on PATH: the pilot script is in {} (submit it from a SLURM login node, or use --dry-run to print it)",
            file.display()
        );
    };
    let status = std::process::Command::new(&sbatch)
        .arg(&file)
        .status()
        .with_context(|| format!("running {}", sbatch.display()))?;
    if !status.success() {
        bail!("sbatch {} failed: {status}", file.display());
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job() -> Job {
        Job {
            name: "fig5 pressure".into(),
            grid: "/data/grids/fig5.yaml".into(),
            out: "/scratch/it's here/results".into(),
            points: 310,
            dem_threads: None,
        }
    }

    fn shellcheck(script: &str) {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("pilot.sbatch");
        std::fs::write(&f, script).unwrap();
        let out = std::process::Command::new("shellcheck")
            .arg("--severity=style")
            .arg(&f)
            .output()
            .expect("shellcheck must be installed (apt-get install shellcheck)");
        assert!(
            out.status.success(),
            "shellcheck:\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            script
        );
    }

    #[test]
    fn default_profile_renders_a_shellcheck_clean_pilot() {
        let s = render(&job(), &Profile::builtin_default()).unwrap();
        assert!(s.contains("#SBATCH --job-name=sweep-fig5_pressure\n"));
        assert!(s.contains("#SBATCH --signal=B:USR1@300\n"));
        assert!(s.contains("#SBATCH --requeue\n"));
        assert!(s.contains("#SBATCH --ntasks-per-node=16\n"));
        assert!(s.contains("#SBATCH --cpus-per-task=1\n"));
        assert!(
            !s.contains("--partition"),
            "no partition unless the profile names one"
        );
        assert!(s.contains("MODE=workers\n"));
        assert!(s.contains("DRAIN_SECONDS=270\n"));
        // The quote in the path survives shell quoting.
        assert!(s.contains(r"OUT='/scratch/it'\''s here/results'"), "{s}");
        // Every #SBATCH line comes before the first command, or sbatch ignores it.
        let first_cmd = s.lines().position(|l| l.starts_with("set -euo")).unwrap();
        let last_sb = s
            .lines()
            .collect::<Vec<_>>()
            .iter()
            .rposition(|l| l.starts_with("#SBATCH"))
            .unwrap();
        assert!(last_sb < first_cmd);
        shellcheck(&s);
    }

    #[test]
    fn yaml_and_toml_profiles_give_the_same_profile() {
        let yaml = "# cluster A\npartition: compute\naccount: \"proj-12\"\nnodes: 4\nntasks_per_node: 32\n\
                    time: 2-00:00:00\nsignal_seconds: 600\nmode: mpi\nmodules:\n  - gcc/12\n  - openmpi/4.1\n\
                    setup: ['export OMP_NUM_THREADS=1']\nsbatch: [--mail-type=END]\n";
        let toml = "partition = \"compute\"\naccount = 'proj-12'\nnodes = 4\nntasks_per_node = 32\n\
                    time = \"2-00:00:00\"  # two days\nsignal_seconds = 600\nmode = \"mpi\"\n\
                    modules = [\"gcc/12\", \"openmpi/4.1\"]\nsetup = [\"export OMP_NUM_THREADS=1\"]\n\
                    sbatch = [\"--mail-type=END\"]\n";
        let mut a = Profile::parse(yaml, "a.yaml").unwrap();
        let b = Profile::parse(toml, "a.toml").unwrap();
        a.name = b.name.clone();
        assert_eq!(a, b);
        assert_eq!(a.nodes, 4);
        assert_eq!(a.mode, Mode::Mpi);
        assert_eq!(a.modules, vec!["gcc/12", "openmpi/4.1"]);
        let s = render(
            &Job {
                dem_threads: Some(4),
                ..job()
            },
            &a,
        )
        .unwrap();
        assert!(s.contains("#SBATCH --partition=compute\n"));
        assert!(s.contains("#SBATCH --account=proj-12\n"));
        assert!(s.contains("#SBATCH --mail-type=END\n"));
        assert!(
            s.contains("#SBATCH --cpus-per-task=4\n"),
            "DEM threads set cpus per task"
        );
        assert!(s.contains("module load gcc/12 openmpi/4.1\nexport OMP_NUM_THREADS=1\n"));
        assert!(s.contains("MODE=mpi\n"));
        assert!(s.contains("SRUN_MPI='pmix'\n"));
        shellcheck(&s);
    }

    #[test]
    fn bad_profiles_name_the_file_line_and_key() {
        let cases = [
            (
                "nodes: 2\npartiton: x\n",
                "p.yaml:2: unknown profile key `partiton`",
            ),
            (
                "nodes: 0\n",
                "p.yaml:1: `nodes`: expected a positive integer",
            ),
            (
                "nodes: many\n",
                "p.yaml:1: `nodes`: expected a positive integer, found `many`",
            ),
            (
                "time: 1:2:3:4\n",
                "p.yaml: `time`: `1:2:3:4` is not a SLURM time",
            ),
            (
                "time: 00:04:00\n",
                "`signal_seconds` (300) must be shorter than the walltime",
            ),
            (
                "partition: \"a b\"\n",
                "p.yaml: `partition`: `a b` contains ` `",
            ),
            ("account: x;rm\n", "contains `;`"),
            (
                "mode: threads\n",
                "p.yaml:1: `mode`: mode `threads` is neither",
            ),
            ("port: 70000\n", "port 70000 is above 65535"),
            ("nodes: 1\nnodes: 2\n", "p.yaml:2: key `nodes` given twice"),
            ("dem:\n  threads: 2\n", "p.yaml:2: nested mappings"),
            ("sbatch: [mail-type=END]\n", "is not one `--option[=value]`"),
            ("modules: [\"a\n", "list not closed"),
        ];
        for (text, want) in cases {
            let e = Profile::parse(text, "p.yaml").unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: `{e}` lacks `{want}`");
        }
    }

    #[test]
    fn walltime_formats() {
        assert_eq!(parse_walltime("30").unwrap(), 1800);
        assert_eq!(parse_walltime("30:15").unwrap(), 1815);
        assert_eq!(parse_walltime("01:00:00").unwrap(), 3600);
        assert_eq!(parse_walltime("1-12").unwrap(), 86400 + 12 * 3600);
        assert_eq!(parse_walltime("2-00:30").unwrap(), 2 * 86400 + 1800);
        assert_eq!(parse_walltime("1-00:00:01").unwrap(), 86401);
        assert!(parse_walltime("0").is_err());
        assert!(parse_walltime("1h").is_err());
        assert!(parse_walltime("-1").is_err());
    }

    #[test]
    fn the_shipped_example_profiles_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/slurm");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if name.ends_with(".profile.yaml") || name.ends_with(".profile.toml") {
                let prof =
                    Profile::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{name}: {e:#}"));
                shellcheck(&render(&job(), &prof).unwrap());
                n += 1;
            }
        }
        assert!(n >= 2, "expected the example profiles in {}", dir.display());
    }
}
