"""Static checks of deploy/k8s and deploy/docker (no cluster here): each file parses and carries
the fields the pieces need to find each other. Prints one line per check and
"N passed, M failed"; exits non-zero on any failure.

    python3 tests/cluster/check_manifests.py [REPO_ROOT]
"""
import pathlib
import sys

import yaml

ROOT = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parents[2])
passed = 0
failed = 0


def check(ok, what):
    global passed, failed
    if ok:
        passed += 1
        print(f"ok   {what}")
    else:
        failed += 1
        print(f"FAIL {what}")


def load_all(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def flag(args, name):
    """Value of --name=V or --name V in a container's args."""
    for i, a in enumerate(args):
        if a.startswith(f"--{name}="):
            return a.split("=", 1)[1]
        if a == f"--{name}" and i + 1 < len(args):
            return args[i + 1]
    return None


k8s = ROOT / "deploy" / "k8s"
docs = {}
for p in sorted(k8s.glob("*.yaml")):
    try:
        ds = load_all(p)
        check(True, f"{p.relative_to(ROOT)} parses ({len(ds)} documents)")
    except yaml.YAMLError as e:
        check(False, f"{p.relative_to(ROOT)} parses: {e}")
        continue
    for d in ds:
        if d.get("kind") == "Kustomization":
            docs[("Kustomization", "kustomization")] = (p, d)
            continue
        ok = all(k in d for k in ("apiVersion", "kind", "metadata")) and d["metadata"].get("name")
        check(bool(ok), f"{p.name}: {d.get('kind')} has apiVersion, kind, metadata.name")
        if ok:
            docs[(d["kind"], d["metadata"]["name"])] = (p, d)


def get(kind, name):
    v = docs.get((kind, name))
    check(v is not None, f"{kind}/{name} exists")
    return v[1] if v else {}


secret = get("Secret", "sweep-token")
check("token" in (secret.get("stringData") or {}) or "token" in (secret.get("data") or {}), "Secret sweep-token has key `token`")

cm = get("ConfigMap", "sweep-grid")
grid_text = (cm.get("data") or {}).get("grid.yaml", "")
try:
    grid = yaml.safe_load(grid_text) or {}
except yaml.YAMLError:
    grid = {}
check(all(k in grid for k in ("name", "models", "grid")), "ConfigMap grid.yaml is a grid (name, models, grid)")

dep = get("Deployment", "sweep-coordinator")
spec = dep.get("spec", {})
check(spec.get("replicas") == 1, "coordinator Deployment has exactly one replica")
check((spec.get("strategy") or {}).get("type") == "Recreate", "coordinator Deployment uses strategy Recreate")
tmpl = spec.get("template", {})
pod_labels = tmpl.get("metadata", {}).get("labels", {})
sel = (spec.get("selector") or {}).get("matchLabels", {})
check(bool(sel) and all(pod_labels.get(k) == v for k, v in sel.items()), "Deployment selector matches its pod labels")
cont = (tmpl.get("spec", {}).get("containers") or [{}])[0]
args = cont.get("args", [])
check(args[:1] == ["coordinator"], "coordinator container runs `sweep coordinator`")
listen = flag(args, "listen") or ""
check(listen.startswith("0.0.0.0:"), "coordinator listens beyond loopback")
port = int(listen.rsplit(":", 1)[1]) if ":" in listen else None
token_file = flag(args, "token-file")
check(token_file is not None, "coordinator has --token-file (required beyond loopback)")
ports = {p.get("name"): p.get("containerPort") for p in cont.get("ports", [])}
check(port in ports.values(), f"coordinator containerPort matches --listen port {port}")
mounts = {m["name"]: m["mountPath"] for m in cont.get("volumeMounts", [])}
vols = {v["name"]: v for v in tmpl.get("spec", {}).get("volumes", [])}


def token_mounted(mounts, vols, token_file, who):
    ok = False
    for name, path in mounts.items():
        v = vols.get(name, {})
        if (v.get("secret") or {}).get("secretName") == "sweep-token" and token_file == f"{path.rstrip('/')}/token":
            ok = True
    check(ok, f"{who}: --token-file is the `token` key of Secret sweep-token")


token_mounted(mounts, vols, token_file, "coordinator")
submit = flag(args, "submit") or ""
grid_mount = [n for n, v in vols.items() if (v.get("configMap") or {}).get("name") == "sweep-grid"]
check(bool(grid_mount) and submit == f"{mounts.get(grid_mount[0], '').rstrip('/')}/grid.yaml", "coordinator --submit is the grid ConfigMap's file")
out = flag(args, "out") or ""
res = [n for n, v in vols.items() if "persistentVolumeClaim" in v]
check(bool(res) and out.startswith(mounts.get(res[0], "//nowhere")), "coordinator --out is on the results PersistentVolumeClaim")
pvc_name = vols.get(res[0], {}).get("persistentVolumeClaim", {}).get("claimName") if res else None
get("PersistentVolumeClaim", pvc_name or "?")

svc = get("Service", "sweep-coordinator")
ssel = svc.get("spec", {}).get("selector", {})
check(bool(ssel) and all(pod_labels.get(k) == v for k, v in ssel.items()), "Service selects the coordinator pod")
sports = svc.get("spec", {}).get("ports", [])
check(any(p.get("port") == port and (p.get("targetPort") in ports or p.get("targetPort") == port) for p in sports),
      "Service port and targetPort reach the coordinator's port")

job = get("Job", "sweep-workers")
js = job.get("spec", {})
check(js.get("completionMode") == "Indexed", "workers are an Indexed Job")
check(isinstance(js.get("completions"), int) and js.get("completions") == js.get("parallelism"), "workers: completions == parallelism")
check("backoffLimitPerIndex" in js, "workers: backoffLimitPerIndex set")
rules = (js.get("podFailurePolicy") or {}).get("rules", [])
check(any(r.get("action") == "Ignore" and any(c.get("type") == "DisruptionTarget" for c in r.get("onPodConditions", [])) for r in rules),
      "workers: evicted/preempted pods are not counted as failures")
jt = js.get("template", {}).get("spec", {})
check(jt.get("restartPolicy") == "Never", "workers: restartPolicy Never (required by backoffLimitPerIndex)")
wc = (jt.get("containers") or [{}])[0]
wargs = wc.get("args", [])
check(wargs[:1] == ["worker"], "worker container runs `sweep worker`")
check(flag(wargs, "coordinator") == f"http://{svc.get('metadata', {}).get('name')}:{port}", "worker --coordinator is the Service name and port")
wmounts = {m["name"]: m["mountPath"] for m in wc.get("volumeMounts", [])}
wvols = {v["name"]: v for v in jt.get("volumes", [])}
token_mounted(wmounts, wvols, flag(wargs, "token-file"), "worker")
check(cont.get("image") == wc.get("image"), "coordinator and workers use the same image")

kust = docs.get(("Kustomization", "kustomization"))
if kust:
    listed = set(kust[1].get("resources", []))
    present = {p.name for p in k8s.glob("*.yaml") if p.name != "kustomization.yaml"}
    check(listed == present, f"kustomization lists every manifest ({sorted(present)})")

# Compose: one coordinator, N workers, the token on both, matching addresses.
compose_path = ROOT / "deploy" / "docker" / "compose.yaml"
try:
    compose = load_all(compose_path)[0]
    check(True, "deploy/docker/compose.yaml parses")
except (yaml.YAMLError, IndexError) as e:
    compose = {}
    check(False, f"deploy/docker/compose.yaml parses: {e}")
services = compose.get("services", {})
check({"coordinator", "worker"} <= set(services), "compose has services coordinator and worker")
co = services.get("coordinator", {})
wo = services.get("worker", {})
cargs = co.get("command", [])
clisten = flag(cargs, "listen") or ""
check(cargs[:1] == ["coordinator"] and clisten.startswith("0.0.0.0:"), "compose coordinator listens beyond loopback")
cport = clisten.rsplit(":", 1)[1] if ":" in clisten else None
check(flag(wo.get("command", []), "coordinator") == f"http://coordinator:{cport}", "compose worker reaches the coordinator service")
check(all("SWEEP_TOKEN" in (s.get("environment") or {}) for s in (co, wo)), "compose passes SWEEP_TOKEN to both")
check(isinstance((wo.get("deploy") or {}).get("replicas"), int), "compose sets the worker replica count")
build = co.get("build", {})
dockerfile = (compose_path.parent / build.get("context", ".") / build.get("dockerfile", "Dockerfile")).resolve()
check(dockerfile.is_file(), f"compose build points at an existing Dockerfile ({dockerfile.name})")
check(services.get("worker", {}).get("image") == co.get("image"), "compose coordinator and worker share the image")

# Dockerfile: multi-stage, MPI as a build argument.
df = (ROOT / "deploy" / "docker" / "Dockerfile").read_text()
froms = [l for l in df.splitlines() if l.startswith("FROM ")]
check(len(froms) >= 2, "Dockerfile is multi-stage")
check("ARG WITH_MPI" in df and "--features mpi" in df, "Dockerfile builds with or without MPI (ARG WITH_MPI)")
check("COPY --from=build" in df, "runtime stage copies the binary from the build stage")

print(f"manifests: {passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
