//! `lanecast demo`: a simulated recording streamed through the client's frame builder to
//! `lanecastd`, in real time or faster. One line a second with the predictions, their error
//! against what then happened and the round-trip latency; a summary and a figure at the end.

mod figure;
mod score;
mod stream;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use lanecast_client::{Client, ClientConfig, FrameBuilder, FrameBuilderConfig, ResponseView};
use lanecast_data::samples::sample_steps;
use lanecast_data::sim::{simulate, SimConfig};
use lanecast_data::{highd, Recording, SampleConfig};
use lanecast_schema::{Status, VehicleGroup};

use score::{Issued, Latencies, Scorer, HORIZONS_S};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Base service name; a lanecastd is started on it unless one already serves it.
    #[arg(long, default_value = lanecast_schema::DEFAULT_SERVICE)]
    pub service: String,
    /// The lanecastd executable to start (default: next to this one, else on PATH).
    #[arg(long)]
    pub daemon: Option<PathBuf>,
    /// Stream the first recording of this highD directory instead of simulating one.
    #[arg(long)]
    pub highd: Option<PathBuf>,
    /// Minutes of traffic to simulate.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = non_negative)]
    pub minutes: f32,
    /// Simulation seed (7 is a test seed: the shipped weights never saw it).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Playback speed: 1 is real time, 10 ten times faster, 0 as fast as the daemon answers.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = non_negative)]
    pub speed: f32,
    /// Target vehicles predicted per tick (one request carries all of them); with
    /// `--every-sample` the most groups one request carries.
    #[arg(long, default_value_t = 8, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u16).range(1..=64), usize::from))]
    pub targets: usize,
    /// Predict exactly the samples of `lanecast eval --split all` on the same recording (every
    /// vehicle with a full history and future, at the sample stride) instead of `--targets`
    /// rotating vehicles per tick: the scored RMSE then equals eval's.
    #[arg(long)]
    pub every_sample: bool,
    /// The figure at the end: STEM.png and STEM.svg.
    #[arg(long, default_value = "demo")]
    pub out: PathBuf,
    /// How long to wait for each response, in milliseconds.
    #[arg(long, default_value_t = 5000)]
    pub timeout_ms: u64,
}

/// A finite number, 0 or more (clap would read `-1` as a flag without `allow_negative_numbers`).
fn non_negative(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not allowed: give 0 or a positive number")),
        Err(e) => Err(format!("'{text}' is not a number: {e}")),
    }
}

/// Model step period of the frame builder and the shipped weights.
const DT: f32 = 0.2;

pub fn run(args: &Args) -> anyhow::Result<()> {
    lanecast_client::protocol::quiet_iceoryx2_logs();
    let (dir, _scratch) = recording_dir(args)?;
    let rec = highd::read_dir(&dir, DT)?
        .into_iter()
        .next()
        .with_context(|| format!("no recording in {}", dir.display()))?;
    let config = ClientConfig::new().service(&args.service).max_groups_per_request(args.targets);
    let (mut client, daemon) =
        crate::daemon::connect_or_start(&config, args.daemon.as_deref(), &Default::default())?;
    let mut demo = Demo::new(args, &rec);
    demo.stream(&mut client)?;
    demo.summary();
    drop(client);
    drop(daemon);
    demo.figure(&dir, &args.out)?;
    demo.verdict()
}

/// The recording to stream: `--highd`, or a fresh simulation in a scratch directory that is
/// removed at the end.
fn recording_dir(args: &Args) -> anyhow::Result<(PathBuf, Option<Scratch>)> {
    if let Some(dir) = &args.highd {
        return Ok((dir.clone(), None));
    }
    let scratch = Scratch::new()?;
    let cfg = SimConfig { minutes: args.minutes, seed: args.seed, ..SimConfig::default() };
    let s = simulate(&cfg, &scratch.0, &mut |_, _| {}).context("simulating the demo recording")?;
    println!(
        "simulated {} min of traffic (seed {}): {} vehicles, {} lane changes",
        args.minutes, args.seed, s.vehicles, s.lane_changes
    );
    Ok((scratch.0.clone(), Some(scratch)))
}

#[derive(Debug)]
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> anyhow::Result<Self> {
        let dir = std::env::temp_dir().join(format!("lanecast-demo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Counters of one printed second.
#[derive(Debug, Default)]
struct Window {
    groups: usize,
    rejected: usize,
    errors: usize,
    round_trips: Latencies,
    /// Vehicles seen at the window's last step.
    vehicles: usize,
    /// The strongest lane-change belief: (probability, direction, target id).
    notable: Option<(f32, &'static str, u64)>,
}

struct Demo<'a> {
    rec: &'a Recording,
    args: &'a Args,
    /// With `--every-sample`: (track id, step) of every sample of the recording.
    samples: std::collections::BTreeSet<(u64, i64)>,
    builders: BTreeMap<u8, FrameBuilder>,
    scorer: Scorer,
    round_trips: Latencies,
    in_daemon: Latencies,
    window: Window,
    groups: usize,
    rejected: BTreeMap<String, usize>,
    /// Failed requests by the client's message.
    failures: BTreeMap<String, usize>,
    requests: usize,
}

impl<'a> Demo<'a> {
    fn new(args: &'a Args, rec: &'a Recording) -> Self {
        let fb = FrameBuilderConfig::default();
        let builders = stream::roads(rec).into_iter().map(|r| (r, FrameBuilder::new(fb))).collect();
        let cfg = SampleConfig::default();
        let samples = match args.every_sample {
            true => rec
                .tracks
                .iter()
                .flat_map(|t| sample_steps(t, &cfg).into_iter().map(|s| (u64::from(t.id), s)))
                .collect(),
            false => Default::default(),
        };
        Self {
            rec,
            args,
            samples,
            builders,
            scorer: Scorer::new(DT),
            round_trips: Latencies::default(),
            in_daemon: Latencies::default(),
            window: Window::default(),
            groups: 0,
            rejected: BTreeMap::new(),
            failures: BTreeMap::new(),
            requests: 0,
        }
    }

    fn stream(&mut self, client: &mut Client) -> anyhow::Result<()> {
        let steps = stream::steps(self.rec);
        let per_second = (1.0 / DT).round() as u64;
        let period = (self.args.speed > 0.0).then(|| Duration::from_secs_f32(DT / self.args.speed));
        let start = Instant::now();
        for (tick, step) in (0u64..).zip(steps.clone()) {
            if let Some(period) = period {
                let due = start + period.mul_f64(tick as f64);
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
            }
            let groups = self.tick(tick, step)?;
            for request in groups.chunks(self.args.targets) {
                self.ask(client, step, request);
            }
            self.scorer.resolve(self.rec, step);
            if (tick + 1) % per_second == 0 {
                self.print_second((step - steps.start + 1) as f32 * DT);
            }
        }
        Ok(())
    }

    /// Feeds one step's objects to the frame builders; the groups to predict at this step.
    fn tick(&mut self, tick: u64, step: i64) -> anyhow::Result<Vec<VehicleGroup>> {
        let timestamp_ns = (tick + 1) * (DT as f64 * 1e9) as u64;
        let history = FrameBuilderConfig::default().history_len;
        let per_road = self.args.targets.div_ceil(self.builders.len().max(1));
        let mut groups = Vec::new();
        self.window.vehicles = 0;
        for (&road, builder) in &mut self.builders {
            let objects = stream::objects_at(self.rec, step, road);
            self.window.vehicles += objects.len();
            builder
                .push_tick(timestamp_ns, &objects)
                .with_context(|| format!("recording step {step}, road {road}"))?;
            let eligible: Vec<u64> = objects
                .iter()
                .filter(|o| {
                    stream::track(self.rec, o.id).is_some_and(|t| stream::has_history(t, step, history))
                })
                .map(|o| o.id)
                .collect();
            let picked = if self.args.every_sample {
                eligible.into_iter().filter(|&id| self.samples.contains(&(id, step))).collect()
            } else {
                let room = self.args.targets - groups.len();
                stream::rotate_pick(&eligible, tick, per_road.min(room))
            };
            for id in picked {
                groups.extend(builder.build(id, u64::from(road), tick).ok());
            }
        }
        Ok(groups)
    }

    fn ask(&mut self, client: &mut Client, step: i64, groups: &[VehicleGroup]) {
        let sent = Instant::now();
        self.requests += 1;
        match client.predict(groups, Duration::from_millis(self.args.timeout_ms)) {
            Ok(view) => {
                let ns = sent.elapsed().as_nanos() as u64;
                self.round_trips.push(ns);
                self.window.round_trips.push(ns);
                self.take(step, groups, &view);
            }
            Err(e) => {
                if self.window.errors == 0 {
                    eprintln!("request failed: {e}");
                }
                self.window.errors += 1;
                *self.failures.entry(e.to_string()).or_default() += 1;
            }
        }
    }

    fn take(&mut self, step: i64, groups: &[VehicleGroup], view: &ResponseView) {
        if let Some(first) = view.first() {
            self.in_daemon.push(first.timing.total_ns);
        }
        for (group, p) in groups.iter().zip(view.iter()) {
            self.groups += 1;
            self.window.groups += 1;
            if p.status() != Some(Status::Ok) {
                self.window.rejected += 1;
                let reason = p.error().map_or_else(|| format!("{:?}", p.status()), |e| e.to_string());
                *self.rejected.entry(reason).or_default() += 1;
                continue;
            }
            let issued = Issued { step, group: Box::new(*group), prediction: Box::new(*p) };
            let (prob, dir) = issued.lane_change();
            if self.window.notable.is_none_or(|(best, _, _)| prob > best) {
                self.window.notable = Some((prob, dir, group.target_id));
            }
            self.scorer.issue(issued);
        }
    }

    fn print_second(&mut self, t: f32) {
        let w = std::mem::take(&mut self.window);
        let vehicles = w.vehicles;
        let notable = w.notable.map_or("-".to_string(), |(p, dir, id)| format!("#{id} {dir} {p:.2}"));
        let [p50, p99] = w.round_trips.quantiles_ms([0.5, 0.99]);
        let (f, cv) = (&self.scorer.fused, &self.scorer.constant_velocity);
        let mut problems = String::new();
        if w.rejected + w.errors > 0 {
            problems = format!("  ({} rejected, {} failed)", w.rejected, w.errors);
        }
        println!(
            "t {t:>4.0} s  {vehicles:>3} vehicles  {:>2} groups  lane change {notable:<16}  \
             RMSE 1/3/5 s {:>4} {:>4} {:>4} m (CV 5 s {:>4})  round trip p50 {} p99 {} ms{problems}",
            w.groups,
            num(f.at(0)),
            num(f.at(2)),
            num(f.at(4)),
            num(cv.at(4)),
            num(p50),
            num(p99),
        );
    }

    fn summary(&self) {
        let s = &self.scorer;
        println!("\n{} groups answered, {} requests failed", self.groups, self.failed());
        for (reason, n) in &self.rejected {
            println!("  rejected {n}: {reason}");
        }
        for (reason, n) in &self.failures {
            println!("  failed {n}: {reason}");
        }
        println!("\nRMSE (m) of {} scored predictions at 5 s", s.fused.count(4));
        println!("{:<22}{}", "", HORIZONS_S.map(|h| format!("{:>8}", format!("{h} s"))).concat());
        for (name, r) in [
            ("fused", &s.fused),
            ("most probable mode", &s.best_mode),
            ("constant velocity", &s.constant_velocity),
        ] {
            println!(
                "{name:<22}{}",
                (0..HORIZONS_S.len()).map(|h| format!("{:>8}", num(r.at(h)))).collect::<String>()
            );
        }
        let q = [0.5, 0.9, 0.99, 0.999, 1.0];
        let fmt = |l: &Latencies| l.quantiles_ms(q).map(|v| format!("{:>8}", num(v))).concat();
        println!(
            "\nlatency (ms) over {} requests      p50     p90     p99   p99.9     max",
            self.round_trips.len()
        );
        println!("{:<30}{}", "round trip", fmt(&self.round_trips));
        println!("{:<30}{}", "in the daemon", fmt(&self.in_daemon));
    }

    fn failed(&self) -> usize {
        self.failures.values().sum()
    }

    /// An error when any request failed or any group was not answered, so that a script or a
    /// soak can rely on the exit code.
    fn verdict(&self) -> anyhow::Result<()> {
        let rejected: usize = self.rejected.values().sum();
        if self.failed() == 0 && rejected == 0 {
            return Ok(());
        }
        let worst = |m: &BTreeMap<String, usize>| {
            m.iter()
                .max_by_key(|(_, n)| **n)
                .map(|(r, n)| format!("; most often ({n}x): {r}"))
                .unwrap_or_default()
        };
        anyhow::bail!(
            "{} of {} requests failed{} and {rejected} of {} groups were not predicted{}",
            self.failed(),
            self.requests,
            worst(&self.failures),
            self.groups,
            worst(&self.rejected)
        )
    }

    fn figure(&self, dir: &std::path::Path, out: &std::path::Path) -> anyhow::Result<()> {
        let Some((issued, truth)) = &self.scorer.showcase else {
            println!("no prediction could be scored: no figure");
            return Ok(());
        };
        let scene = figure::scene(issued, truth, dir, self.rec)?;
        let files = lanecast_plot::render(&scene, out)?;
        let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
        println!("\nfigure of #{} at step {}: {}", issued.group.target_id, issued.step, names.join(", "));
        Ok(())
    }
}

/// Two decimals, or `-` while there is nothing to show yet.
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".to_string()
    }
}
