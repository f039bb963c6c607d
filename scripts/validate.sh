#!/usr/bin/env bash
# Reproduce the paper (Sano & Hayakawa; SPEC.md): run its sweeps and a study
# of the choices it leaves open with `granjet ensemble`, analyse and plot
# them, compare contact dynamics with LAMMPS, and write docs/validation.md.
#
#   scripts/validate.sh [--quick] [--output DIR] [--docs DIR] [--jobs N]
#                       [--threads-per-run N] [--no-lammps] [--dry-run]
#                       [--choices REGEX]
#
#   (full)   DIR (default validation/) gets patterns/, rheology/ and
#            choices/NAME/ (one ensemble each: runs/*.h5, combined.h5),
#            logs/ (ensemble, analyse and plot output) and status.tsv;
#            the report goes to DOCS (default docs/): validation.md,
#            figures/*.png, lammps_collisions.{json,md}.
#            Resumable: rerun the same command and finished runs are kept.
#   --quick  a tiny version of every step for CI (6 small runs, ~1 minute):
#            everything, report included, goes to a temporary directory
#            (or DIR if given); nothing is written to docs/.
#   --choices REGEX  only the choices-study entries whose name matches
#            (grep -E; default all: dz_2.5 dz_10 dr_R_over_10 dr_2R_over_5
#            window_narrow window_wide grain_centre e_eff_e rotation_locked)
#   --dry-run  write the sweep files and list every ensemble's runs and their
#            state (granjet ensemble --dry-run); run, analyse, plot nothing.
# Exit status: 0 if every step succeeded, 1 if any failed (the report is
# still written, marking what is missing), 2 bad usage.
set -uo pipefail

here=$(cd "$(dirname "$0")/.." && pwd)
quick=0
out=""
docs=""
jobs=""
tpr=1
lammps=1
dry=0
choices_re=""
usage() { sed -n '6,10p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --output) [ $# -ge 2 ] || usage; out=$2; shift ;;
    --output=*) out=${1#*=} ;;
    --docs) [ $# -ge 2 ] || usage; docs=$2; shift ;;
    --docs=*) docs=${1#*=} ;;
    --jobs) [ $# -ge 2 ] || usage; jobs=$2; shift ;;
    --jobs=*) jobs=${1#*=} ;;
    --threads-per-run) [ $# -ge 2 ] || usage; tpr=$2; shift ;;
    --threads-per-run=*) tpr=${1#*=} ;;
    --no-lammps) lammps=0 ;;
    --choices) [ $# -ge 2 ] || usage; choices_re=$2; shift ;;
    --choices=*) choices_re=${1#*=} ;;
    --dry-run) dry=1 ;;
    -h|--help) usage ;;
    *) echo "validate.sh: unknown argument '$1'" >&2; usage ;;
  esac
  shift
done

# granjet: $GRANJET, else this tree's build, else the PATH.
granjet=${GRANJET:-}
if [ -z "$granjet" ]; then
  if [ -x "$here/build/granjet" ]; then granjet=$here/build/granjet; else granjet=$(command -v granjet || true); fi
fi
if [ -z "$granjet" ] || [ ! -x "$granjet" ]; then
  echo "validate.sh: no granjet binary (build it: bash scripts/setup.sh test, or set GRANJET)" >&2
  exit 1
fi
py=/usr/bin/python3

if [ "$quick" = 1 ]; then
  [ -n "$out" ] || out=$(mktemp -d "${TMPDIR:-/tmp}/granjet-validate-quick.XXXXXX")
  [ -n "$docs" ] || docs=$out/docs
  [ -n "$jobs" ] || jobs=2
else
  [ -n "$out" ] || out=$here/validation
  [ -n "$docs" ] || docs=$here/docs
fi
mkdir -p "$out/logs" "$out/choices" || exit 1
out=$(cd "$out" && pwd)
if [ "$dry" = 0 ]; then
  mkdir -p "$docs/figures" || exit 1
  docs=$(cd "$docs" && pwd)
fi
status=$out/status.tsv
printf 'step\texit\tseconds\tcommand\n' > "$status"
failed=0
jobs_args=()
[ -n "$jobs" ] && jobs_args=(--jobs "$jobs")

# step NAME LOG CMD...: run, log, record the exit status; never stop.
step() {
  local name=$1 log=$2; shift 2
  local t0=$SECONDS rc
  echo "== $name: $*"
  "$@" > "$log" 2>&1 < /dev/null
  rc=$?
  printf '%s\t%d\t%d\t%s\n' "$name" "$rc" "$((SECONDS - t0))" "$*" >> "$status"
  if [ "$rc" != 0 ]; then
    failed=1
    echo "   FAILED (exit $rc); last lines of $log:" >&2
    tail -n 5 "$log" >&2
  fi
  return "$rc"
}

ensemble() {  # ensemble NAME SWEEP: run, then analyse the combined file
  local name=$1 sweep=$2 dir=$out/$1 logname=${1//\//-}
  if [ "$dry" = 1 ]; then
    echo "== $name ($sweep):"
    "$granjet" ensemble "$sweep" --output "$dir" --dry-run < /dev/null || failed=1
    return
  fi
  step "ensemble $name" "$out/logs/$logname.ensemble.log" \
    "$granjet" ensemble "$sweep" --output "$dir" "${jobs_args[@]}" --threads-per-run "$tpr" --quiet
  if [ -f "$dir/combined.h5" ]; then
    step "analyse $name" "$out/logs/$logname.analyse.txt" "$granjet" analyse "$dir/combined.h5"
  else
    printf '%s\t%s\t0\tno %s\n' "analyse $name" "skipped" "$dir/combined.h5" >> "$status"
    failed=1
  fi
}

# ---- (a), (b): the paper's sweeps (quick: tiny stand-ins) ----
if [ "$quick" = 1 ]; then
  base_set=('"jet.grains" = 1500' '"jet.diameter" = 6' '"target.diameter" = 8' '"run.t_max" = 40'
            '"analysis.window_start" = 10' '"analysis.window_end" = 35' '"jet.phi_tilde" = 0.5')
  patterns=$out/quick-patterns.toml
  cat > "$patterns" <<'EOF'
# validate.sh --quick: the cone -> sheet sweep in miniature (D_tar/D_jet 0.5 and 3)
preset = "cone"
replicate = "jet.seed"
[set]
"jet.grains" = 600
"run.t_max" = 30
"output.snapshot_every" = 0
[axes]
"target.diameter" = [2.25, 13.5]
"jet.seed" = [1]
EOF
  rheology=$out/quick-rheology.toml
  {
    echo '# validate.sh --quick: the rheology sweep in miniature (phi_tilde 0.5, mu 0.2, two seeds)'
    echo 'preset = "rheology"'
    echo 'replicate = "jet.seed"'
    echo '[set]'
    printf '%s\n' "${base_set[@]}"
    echo '[axes]'
    echo '"jet.seed" = {from = 1, to = 2}'
  } > "$rheology"
  seeds='{from = 1, to = 2}'
  frictions_both='[0.2]'
else
  base_set=('"jet.phi_tilde" = 0.5')
  patterns=$here/sweeps/paper-patterns.toml
  rheology=$here/sweeps/paper-rheology.toml
  seeds='{from = 1, to = 5}'
  frictions_both='[0.2, 0.0]'
fi
ensemble patterns "$patterns"
ensemble rheology "$rheology"

# ---- (c): the choices the paper leaves open, at phi_tilde = 0.5 ----
# The base is the rheology preset at phi_tilde 0.5 (quick: the quick jet);
# its derived window, R_tar and e come from `granjet info` of that base.
info_args=()
for kv in "${base_set[@]}"; do
  k=$(printf '%s' "$kv" | sed -E 's/^"([^"]+)" = (.*)$/\1/')
  v=$(printf '%s' "$kv" | sed -E 's/^"([^"]+)" = (.*)$/\2/')
  info_args+=(--set "$k=$v")
done
info=$("$granjet" info --preset rheology "${info_args[@]}" 2>&1)
ws=$(printf '%s\n' "$info" | awk '/^window/ {print $2}')
we=$(printf '%s\n' "$info" | awk '/^window/ {print $4}')
r_tar=$(printf '%s\n' "$info" | awk '/^R_tar/ {gsub(",", "", $3); print $3}')
e_val=$(printf '%s\n' "$info" | awk '$1 == "e" {print $2}')
t_max=$(printf '%s\n' "$info" | awk '/^t_max/ {gsub(",", "", $3); print $3}')
z_start=$(printf '%s\n' "$info" | awk '$1 == "jet" {for (i = 1; i <= NF; ++i) if ($i == "=") print $(i + 1)}')
if [ -z "$ws" ] || [ -z "$we" ] || [ -z "$r_tar" ] || [ -z "$e_val" ] || [ -z "$t_max" ] || [ -z "$z_start" ]; then
  echo "validate.sh: cannot read the base's window, R_tar, e, t_max or z_start from 'granjet info':" >&2
  printf '%s\n' "$info" >&2
  failed=1
else
  calc() { awk "BEGIN {printf \"%.10g\", $1}"; }
  len=$(calc "$we - $ws")
  # Narrower: the middle half of the default window. Wider: 15 d/u0 more at
  # each end (from 1 d/u0 after the first contact t_front = z_start - d, to
  # 1 d/u0 before t_max at most).
  n_ws=$(calc "$ws + $len / 4"); n_we=$(calc "$we - $len / 4")
  w_ws=$(calc "($ws - 15 > $z_start) ? $ws - 15 : $z_start")
  w_we=$(calc "($we + 15 < $t_max - 1) ? $we + 15 : $t_max - 1")
  # The table: NAME | frictions | TOML lines of the one change (';'-separated) | what it is.
  # Analysis-only choices need a re-run all the same (the analysis streams).
  # e_eff and target.rotation are run frictional only: with mu = 0, e_bar = e
  # and no torque acts, so both choices leave the frictionless case unchanged.
  choices_table="\
dz_2.5|both|\"analysis.dz\" = 2.5|near-wall layer dz = 2.5 d (default 5)
dz_10|both|\"analysis.dz\" = 10|near-wall layer dz = 10 d (default 5)
dr_R_over_10|both|\"analysis.dr\" = $(calc "$r_tar / 10")|radial bins dr = R_tar/10 (default R_tar/5)
dr_2R_over_5|both|\"analysis.dr\" = $(calc "2 * $r_tar / 5")|radial bins dr = 2 R_tar/5 (default R_tar/5)
window_narrow|both|\"analysis.window_start\" = $n_ws;\"analysis.window_end\" = $n_we|averaging window $n_ws..$n_we, the middle half (default $ws..$we)
window_wide|both|\"analysis.window_start\" = $w_ws;\"analysis.window_end\" = $w_we|averaging window $w_ws..$w_we, 15 d/u0 more at each end (default $ws..$we)
grain_centre|both|\"analysis.contact_binning\" = \"grain_centre\"|contact stress binned half to each grain centre (default: contact point)
e_eff_e|frictional|\"analysis.e_eff\" = $e_val|e_eff = e = $e_val in the EOS and kinetic theory (default e_bar)
rotation_locked|frictional|\"target.rotation\" = \"locked\"|wall particles do not spin (default free)"
  if [ "$quick" = 1 ]; then
    choices_table=$(printf '%s\n' "$choices_table" | grep -E '^(dz_2\.5)\|')
  fi
  if [ -n "$choices_re" ]; then
    choices_table=$(printf '%s\n' "$choices_table" | grep -E "^($choices_re)\|" || true)
    [ -n "$choices_table" ] || { echo "validate.sh: --choices '$choices_re' matches no choice" >&2; exit 2; }
  fi
  printf 'name\tfrictions\tchange\tdescription\n' > "$out/choices/choices.tsv"
  while IFS='|' read -r name fr change desc; do
    [ -n "$name" ] || continue
    if [ "$fr" = both ]; then mus=$frictions_both; else mus='[0.2]'; fi
    sweep=$out/choices/$name.toml
    {
      echo "# validate.sh choices study: $desc"
      echo "# the base rheology at phi_tilde 0.5 with one change"
      echo 'preset = "rheology"'
      echo 'replicate = "jet.seed"'
      echo '[set]'
      printf '%s\n' "${base_set[@]}"
      printf '%s\n' "$change" | tr ';' '\n'
      echo '[axes]'
      echo "\"contact.mu\" = $mus"
      echo "\"jet.seed\" = $seeds"
    } > "$sweep"
    printf '%s\t%s\t%s\t%s\n' "$name" "$fr" "$change" "$desc" >> "$out/choices/choices.tsv"
    ensemble "choices/$name" "$sweep"
  done <<< "$choices_table"
fi

if [ "$dry" = 1 ]; then
  echo "dry run: sweep files under $out; nothing run"
  exit "$failed"
fi

# ---- granjet plot (its own figures; the report draws what it needs itself) ----
if [ "$quick" = 1 ]; then
  plot_files=()
  for d in patterns rheology; do [ -f "$out/$d/combined.h5" ] && plot_files+=("$out/$d/combined.h5"); done
  for f in "$out"/rheology/runs/*.h5; do [ -f "$f" ] && plot_files+=("$f"); break; done
  if [ ${#plot_files[@]} -gt 0 ]; then
    step "plot quick" "$out/logs/plot.log" "$granjet" plot "${plot_files[@]}" --output "$docs/figures/granjet-plot"
  fi
else
  for d in patterns rheology; do
    [ -f "$out/$d/combined.h5" ] && step "plot $d" "$out/logs/plot-$d.log" \
      "$granjet" plot "$out/$d/combined.h5" --output "$docs/figures/granjet-plot/$d"
  done
  for c in "$out"/choices/*/combined.h5; do
    [ -f "$c" ] || continue
    name=$(basename "$(dirname "$c")")
    step "plot choices/$name" "$out/logs/plot-choices-$name.log" "$granjet" plot "$c" --output "$out/plots/choices-$name"
  done
fi

# ---- contact dynamics against LAMMPS ----
if [ "$lammps" = 1 ]; then
  if ! command -v lmp > /dev/null 2>&1; then
    echo "validate.sh: lmp not found; installing Debian's lammps (apt-get install -y lammps)"
    if [ "$(id -u)" = 0 ]; then
      DEBIAN_FRONTEND=noninteractive apt-get install -y -q lammps > "$out/logs/apt-lammps.log" 2>&1 || true
    fi
  fi
  lq=()
  [ "$quick" = 1 ] && lq=(--quick)
  step "lammps collisions" "$out/logs/lammps.log" \
    "$py" "$here/scripts/lammps_collisions.py" --granjet "$granjet" --output "$docs" "${lq[@]}"
fi

# ---- the report ----
rq=()
[ "$quick" = 1 ] && rq=(--quick)
step "report" "$out/logs/report.log" "$py" "$here/scripts/validation_report.py" "$out" "$docs" \
  --granjet "$granjet" "${rq[@]}"
echo "report: $docs/validation.md   (steps: $status)"
if [ "$failed" != 0 ]; then
  echo "validate.sh: some steps failed (see $status)" >&2
  exit 1
fi
exit 0
