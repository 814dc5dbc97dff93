//! Command-line arguments (clap derive), one subcommand per verb.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "mmcgan",
    version,
    about = "MMC-GAN target-area likelihood for the Toyota HSR"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate, inspect and calibrate the synthetic carry-and-place data set.
    #[command(subcommand)]
    #[cfg(feature = "train")]
    Dataset(DatasetCommand),
    /// Train, query and check the PV-DM sentence-vector model.
    #[command(subcommand)]
    #[cfg(feature = "train")]
    Pvdm(PvdmCommand),
    /// Train the pipeline (PV-DM, extractor, G and D) and write a model directory.
    #[cfg(feature = "train")]
    Train(TrainArgs),
    /// Run the paper's evaluation protocol and write a report (Markdown, JSON, PNG).
    #[cfg(feature = "train")]
    Eval(EvalArgs),
    /// Score one observation for one instruction with a model directory; prints JSON.
    Predict(PredictArgs),
    /// Fit the calibration of a model directory's D (temperature, and a class bias
    /// where cross-validation prefers it) on a data set's validation split, measure
    /// ECE and the calibrated accuracy on its test split, and record them in the
    /// manifest (with a reliability diagram PNG).
    #[cfg(feature = "train")]
    Calibrate(ModelCalibrateArgs),
    /// A model directory's answers (D's own and calibrated, as the node gives them)
    /// on the validation and test splits of any data set: accuracy, binarised
    /// accuracy, ECE and confusion, as JSON.
    #[cfg(feature = "train")]
    Score(ScoreArgs),
    /// The geometric baseline (free square from the depth and pose, the rule, keyword
    /// matching) on a data set's validation and test splits.
    #[cfg(feature = "train")]
    Geometric(GeometricArgs),
    /// Linear probes of what x_inst, x_c and x_v carry (named furniture, object,
    /// context, furniture in view, height band, free space), on a data set's test split.
    #[cfg(feature = "train")]
    Probe(ProbeArgs),
    /// Run the ROS 2 node: depth, joint states, camera height and instructions in,
    /// ranked A1-A4 likelihoods out on /target_area_likelihood. ROS options follow
    /// --ros-args (-r from:=to, -r __ns:=/ns, -r __node:=name, -p name:=value,
    /// --params-file FILE, --log-level LEVEL).
    Node(NodeArgs),
    /// Send an instruction to a running node over DDS, wait for its answer and print
    /// the ranking (no ROS install needed).
    Instruct(InstructArgs),
    /// Run the node's logic over a bag without DDS, as fast as the machine allows,
    /// and write its answers (a bag with /target_area_likelihood, and JSON lines).
    /// The node's topic names follow the ROS arguments after --ros-args as
    /// `mmcgan node` resolves them (-r __ns:=/ns, -r __node:=name, -r from:=to).
    Replay(ReplayArgs),
    /// rosbag2 bags: info, synth, play, record.
    #[command(subcommand)]
    Bag(BagCommand),
}

/// What a bag tool does when part of a bag cannot be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DamageArg {
    /// Stop with an error naming the file, the record and how much was read.
    Stop,
    /// Say what was skipped and how much was read, and go on.
    Skip,
}

impl From<DamageArg> for mmcgan::bag::OnDamage {
    fn from(d: DamageArg) -> Self {
        match d {
            DamageArg::Stop => Self::Stop,
            DamageArg::Skip => Self::Skip,
        }
    }
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The bag directory (MCAP or SQLite3 storage).
    pub bag: PathBuf,
    /// Output directory (must not exist): answers.jsonl, summary.json and the bag
    /// `answers/`. Default: `replay-<bag name>` in the current directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Areas file. Default: the bag's own `areas.toml` when it has one (bags from
    /// `mmcgan bag synth`), else config/areas.toml.
    #[arg(long)]
    pub areas: Option<PathBuf>,
    /// When part of the bag is unreadable.
    #[arg(long, value_enum, default_value = "stop")]
    pub on_damage: DamageArg,
    /// Read the bag's topic FROM as the node's input TO (FROM:=TO, repeatable), e.g.
    /// --remap /hsrb/joint_states:=/joint_states for a bag with ROS 1 names.
    #[arg(long, value_name = "FROM:=TO")]
    pub remap: Vec<String>,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct BagSynthArgs {
    /// The bag directory to write (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, value_enum, default_value = "tour")]
    pub scenario: mmcgan::dataset::scenario::Scenario,
    /// Candidate areas the head visits (1 to 8).
    #[arg(long, default_value_t = 3)]
    pub areas: usize,
    /// Instructions after the tour (1 to 100).
    #[arg(long, default_value_t = 4)]
    pub instructions: usize,
    /// Depth frame rate, Hz.
    #[arg(long, default_value_t = 30.0)]
    pub depth_hz: f64,
    /// Seconds the head rests on each area.
    #[arg(long, default_value_t = 1.5)]
    pub dwell: f64,
}

#[derive(Debug, Args)]
pub struct PlayArgs {
    /// The bag directory (MCAP or SQLite3 storage).
    pub bag: PathBuf,
    /// Playback speed factor.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Publish /clock (rosgraph_msgs/Clock) at this rate in Hz (40 when given alone).
    #[arg(long, num_args = 0..=1, default_missing_value = "40")]
    pub clock: Option<f64>,
    /// Play the bag again and again until interrupted.
    #[arg(long = "loop")]
    pub loop_: bool,
    /// Only these topics (default: all).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Seconds to wait before playing (for subscribers to be discovered).
    #[arg(long, default_value_t = 0.0)]
    pub delay: f64,
    /// When part of the bag is unreadable.
    #[arg(long, value_enum, default_value = "stop")]
    pub on_damage: DamageArg,
    /// Write the timing of every published message (scheduled and actual, JSON) here.
    #[arg(long)]
    pub timing: Option<PathBuf>,
    /// Publish the bag's topic FROM as TO (FROM:=TO, repeatable), as
    /// `ros2 bag play --remap`.
    #[arg(long, value_name = "FROM:=TO")]
    pub remap: Vec<String>,
}

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The bag directory to write (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Topics, as TOPIC or TOPIC:=pkg/msg/Type. Without a type, the node's own
    /// topics have known types and others are looked up in DDS discovery.
    #[arg(required = true)]
    pub topics: Vec<String>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Stop after this many messages in all.
    #[arg(long)]
    pub max_messages: Option<u64>,
}

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Topics, types, counts and duration of a bag, as `ros2 bag info` prints them.
    Info {
        /// The bag directory.
        bag: PathBuf,
        /// When part of the bag is unreadable.
        #[arg(long, value_enum, default_value = "skip")]
        on_damage: DamageArg,
    },
    /// Write a scenario bag from the data set generator, with the expected class of
    /// every area for every instruction in its metadata and its areas file beside.
    #[cfg(feature = "train")]
    Synth(BagSynthArgs),
    /// Publish a bag over DDS as `ros2 bag play` does.
    Play(PlayArgs),
    /// Record topics from DDS into a bag as `ros2 bag record` does.
    Record(RecordArgs),
}

#[derive(Debug, Args)]
pub struct NodeArgs {}

#[derive(Debug, Args)]
pub struct InstructArgs {
    /// The instruction, e.g. "Put away the milk".
    pub instruction: String,
    /// Context sentence for this instruction only (the node's own context is kept).
    #[arg(long)]
    pub context: Option<String>,
    /// The node to ask: its `rank_areas` service is NODE/rank_areas, resolved in this
    /// command's namespace (`--ros-args -r __ns:=/robot2`).
    #[arg(long, default_value = "target_area_node")]
    pub node: String,
    /// Seconds to wait for the node and its answer.
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    /// Print the answer as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Which loop trains E, G and D.
#[cfg(feature = "train")]
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TrainerArg {
    /// `train::cnn` and `train::plain`: plain buffers on the gemm kernel (E, D and G
    /// 2.3-2.9x faster).
    Fast,
    /// candle's autograd, as the shipped models were trained: the same steps and
    /// draws, other rounding, so nearby rather than identical results.
    Candle,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Data set directory (from `mmcgan dataset synth`).
    #[arg(long)]
    pub data: PathBuf,
    /// E's and D's training loop (`candle` reproduces the shipped models byte for byte).
    #[arg(long, value_enum, default_value = "fast")]
    pub trainer: TrainerArg,
    /// Model directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of PV-DM, E and the D trials (each part derives its own stream).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Grammar sentences PV-DM is trained on (the paper used 4.72 million).
    #[arg(long, default_value_t = 1_000_000)]
    pub corpus_sentences: usize,
    #[arg(long, default_value_t = 100)]
    pub extractor_epochs: usize,
    /// Epochs of G and D.
    #[arg(long, default_value_t = 100)]
    pub epochs: usize,
    /// Judge and keep D, at the end of each epoch, as the exponential moving average
    /// of its weights over about this many epochs (after a warm-up; off: the paper's
    /// procedure, D's weights at the end of each epoch). The fast trainer only.
    #[arg(long, value_parser = positive_epochs)]
    pub ema_epochs: Option<f64>,
    #[command(flatten)]
    pub gan: GanArgs,
    /// baseline, gan, cgan, wgan (Arjovsky et al.: 5 critic steps per G step,
    /// RMSProp, clipping) or wgan-gp (Gulrajani et al.: a gradient penalty).
    #[arg(long, default_value = "cgan")]
    pub method: String,
    /// D structure, 1 to 5 (tab:config).
    #[arg(long, default_value_t = 4)]
    pub structure: usize,
    /// I, I+C, V or I+C+V.
    #[arg(long, default_value = "I+C+V")]
    pub inputs: String,
    /// Trials of D; the one with the best validation accuracy is kept.
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// standard or unseen-areas.
    #[arg(long, default_value = "standard")]
    pub splitting: String,
    /// Take PV-DM and E from this model directory instead of training them.
    #[arg(long)]
    pub reuse: Option<PathBuf>,
    /// With --reuse: keep its PV-DM and E's configuration, but train E afresh on this
    /// data set's training split (--extractor-epochs, the best on validation kept).
    #[arg(long, requires = "reuse")]
    pub retrain_extractor: bool,
    /// E's input: add the height plane (depth back-projected with the camera pose
    /// into heights above the target surface). Off in the paper's configuration.
    #[arg(long)]
    pub height_plane: bool,
    /// E's second head: trained beside the class head to name the furniture kind in
    /// view (from the training samples' records). Off in the paper's configuration.
    #[arg(long)]
    pub kind_head: bool,
    /// E's third head: regresses the area's free square and the share of it in view
    /// (from the training samples' records). Off in the paper's configuration.
    #[arg(long)]
    pub space_head: bool,
    /// E's metadata: add the free space measured geometrically without a map (the
    /// largest free square on the target plane in a few windows around the aim
    /// point, and the share of each observed). Off in the paper's configuration.
    #[arg(long)]
    pub plane_features: bool,
    /// x_inst and x_c: append what linear heads on the sentence vectors read from them
    /// (named furniture, I_Y / I_N, object and its expected size; context type and
    /// furniture), fitted on the training split. Off in the paper's configuration.
    #[arg(long)]
    pub language_heads: bool,
    /// With the language heads, x_inst and x_c are the heads' values alone (PV-DM's
    /// vectors feed only the heads), so paraphrases the heads read alike answer alike.
    #[arg(long)]
    pub heads_only: bool,
    /// x_v: append the area's map entry (furniture, extent, head room, reach depth) and
    /// the free space measured inside the extent as the geometric baseline measures it;
    /// the node then needs size, clearance and reach for each area. Off in the paper's
    /// configuration.
    #[arg(long)]
    pub map_features: bool,
    /// x_real is the paper's [x_inst, x_c, x_v]: with --reuse, its models' PV-DM and
    /// E alone, none of their language heads, map features or rule factors.
    #[arg(long)]
    pub paper_inputs: bool,
    /// After x_v: the labelling rule's factors evaluated on the measured area and the
    /// language heads' readings (free space against the expected object, head room,
    /// reach, a named furniture of another kind, the object's source) and the
    /// geometric baseline's class; needs the language heads and --map-features. Off
    /// in the paper's configuration.
    #[arg(long)]
    pub rule_features: bool,
    /// What E is trained on: label (the paper) or vision (the rule's class without
    /// the sentences' furniture, from the training samples' recorded facts).
    #[arg(long, default_value = "label")]
    pub extractor_target: String,
    /// Real sentences for PV-DM's corpus: an ALFRED TSV (e.g.
    /// ../shared/data/instructions/alfred/alfred_goals_and_steps.tsv.gz); its train
    /// split is spread through the grammar corpus, the other splits held out.
    #[arg(long)]
    pub real_corpus: Option<PathBuf>,
    /// PV-DM inference passes per sentence (gensim's default 10).
    #[arg(long, default_value_t = 10)]
    pub pvdm_infer_epochs: usize,
    /// Replace the files of an existing model directory.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub quiet: bool,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct ModelCalibrateArgs {
    /// Model directory (its manifest is rewritten with the calibration).
    #[arg(long)]
    pub models: PathBuf,
    /// The data set the models were trained on (checked against the manifest).
    #[arg(long)]
    pub data: PathBuf,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct ScoreArgs {
    /// Model directory.
    #[arg(long)]
    pub models: PathBuf,
    /// Data set directory (any: on the one the models were trained on only the test
    /// split is new to them).
    #[arg(long)]
    pub data: PathBuf,
    /// standard (the random split) or unseen-areas.
    #[arg(long, default_value = "standard")]
    pub splitting: String,
    /// Also write every validation and test answer as CSV (split, sample id, label,
    /// then the calibrated A1-A4 probabilities, D's own when the manifest has no
    /// calibration), for error analysis.
    #[arg(long)]
    pub answers_out: Option<PathBuf>,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct GeometricArgs {
    /// Data set directory.
    #[arg(long)]
    pub data: PathBuf,
    /// standard or unseen-areas.
    #[arg(long, default_value = "standard")]
    pub splitting: String,
    /// Also write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write, for every sample, the map-free plane features (what
    /// `train --plane-features` joins to E's metadata) as CSV here: sample id, then
    /// the values of measure::plane_features.
    #[arg(long)]
    pub plane_features_out: Option<PathBuf>,
    /// Write a CSV of every sample: id, then the values of
    /// measure::map_features (the area's map entry and free space inside it).
    #[arg(long)]
    pub map_features_out: Option<PathBuf>,
    /// Write a CSV of every sample: id, then the baseline's verdict (class index 0-3,
    /// free square m, share visible, object index into the catalogue or -1, named
    /// furniture index in FurnitureKind::ALL or -1, context furniture likewise).
    #[arg(long)]
    pub verdicts_out: Option<PathBuf>,
    /// Score the labeling rule on recorded facts instead of the measurement, for the
    /// ceilings of what the inputs allow: `true-facts` (the label before noise),
    /// `in-view-free` / `in-view-occupied` (the true facts with the free square a
    /// noise-free frame shows, unseen cells counted free / occupied; needs a data set
    /// that records `free_square_in_view_m`), `measured-free` (the true facts with the
    /// free square the baseline measures: what its measurement alone costs).
    #[arg(long)]
    pub oracle: Option<String>,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct ProbeArgs {
    /// Model directory whose PV-DM and E give the features.
    #[arg(long)]
    pub models: PathBuf,
    /// Data set directory: probes are fitted on its training split, scored on test.
    #[arg(long)]
    pub data: PathBuf,
    /// standard or unseen-areas.
    #[arg(long, default_value = "standard")]
    pub splitting: String,
    /// Also write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also measure the sentence model on real held-out instructions: an ALFRED TSV
    /// (token coverage, and a furniture probe fitted on its train split's goals).
    #[arg(long)]
    pub real: Option<PathBuf>,
    /// Override the PV-DM model's inference passes (to measure what they buy).
    #[arg(long)]
    pub infer_epochs: Option<usize>,
    /// Also write x_real of every sample for outside learners: PATH.f32 (rows of
    /// [x_inst, x_c, x_v] as PV-DM and E give them, without language heads or map
    /// features, little-endian f32) and PATH.json (dimensions, labels,
    /// splits, sample ids), as benches/reference/x_real_learners.py reads them.
    #[arg(long)]
    pub features_out: Option<PathBuf>,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Model directory whose PV-DM and E give x_real (from `mmcgan train`).
    #[arg(long)]
    pub models: PathBuf,
    /// Data set directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Report directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Random trials per configuration.
    #[arg(long, default_value_t = 10)]
    pub trials: usize,
    #[arg(long, default_value_t = 100)]
    pub epochs: usize,
    /// D as the moving average of its weights over about this many epochs (see
    /// `train --ema-epochs`; off: the paper's procedure).
    #[arg(long, value_parser = positive_epochs)]
    pub ema_epochs: Option<f64>,
    #[command(flatten)]
    pub gan: GanArgs,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Comma-separated parts: results (tab:results), structures (tab:results2), unseen.
    #[arg(long, default_value = "results,structures,unseen")]
    pub parts: String,
    /// Trials run at once, each on one thread (default: one per core; with 1, the
    /// trial's matrix products use every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Keep the finished trials of OUT/trials.jsonl and run only the missing ones.
    #[arg(long)]
    pub resume: bool,
    /// Run only these cells, METHOD:INPUTS:STRUCTURE, comma-separated (e.g.
    /// baseline:I+C+V:1,baseline:I:4): a few rows first, the rest later with --resume.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// With --resume: train nothing, write the report from the finished trials (cells
    /// with fewer trials than asked show their count).
    #[arg(long, requires = "resume")]
    pub report_only: bool,
    /// Fit the language heads on each splitting's training split of DATA, as before
    /// 2026-12-24, instead of using the models' own (which are used, like their PV-DM
    /// and E, on a data set of another seed than the one they were fitted on).
    #[arg(long)]
    pub refit_heads: bool,
    /// x_real is the paper's [x_inst, x_c, x_v]: the models' PV-DM vectors and E's
    /// features alone, none of their language heads, map features or rule factors.
    #[arg(long)]
    pub paper_inputs: bool,
    /// Epochs of the extractor retrained for the unseen-areas part.
    #[arg(long, default_value_t = 100)]
    pub extractor_epochs: usize,
    /// E's (unseen areas) and D's training loop; `candle` is the loop of the journal
    /// in models/eval-paper before 2026-12-17.
    #[arg(long, value_enum, default_value = "fast")]
    pub trainer: TrainerArg,
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Model directory (defaults to the shipped models/).
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Depth image: 16-bit grey PNG in millimetres (0 = no data).
    #[arg(long)]
    pub depth: PathBuf,
    /// Camera height above the floor, m.
    #[arg(long, allow_hyphen_values = true)]
    pub camera_height: f64,
    /// Target area height above the floor, m.
    #[arg(long, allow_hyphen_values = true)]
    pub target_height: f64,
    /// Head tilt, rad (negative looks down).
    #[arg(long, allow_hyphen_values = true)]
    pub camera_angle: f64,
    /// The area's map entry, for models trained with --map-features: its furniture
    /// (table, drawer, desk or shelf).
    #[arg(long)]
    pub furniture: Option<String>,
    /// ... its extent along the view and across it, m (e.g. 0.45,0.53).
    #[arg(long, value_delimiter = ',')]
    pub area_size: Option<Vec<f64>>,
    /// ... its free height above the surface, m (omit: open above).
    #[arg(long)]
    pub clearance: Option<f64>,
    /// ... the distance of its centre beyond the furniture's front edge, m.
    #[arg(long)]
    pub reach: Option<f64>,
    /// ... optional: where the furniture's side edges lie across the view from the
    /// area's centre, m, right (<= 0) and left (>= 0) (e.g. -0.75,0.25).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub side_edges: Option<Vec<f64>>,
    /// Without those flags the entry comes from this areas file: the area named by
    /// --area, or else the one whose observation is --depth.
    #[arg(long, default_value = "config/areas.toml")]
    pub areas: PathBuf,
    /// The area of --areas whose map entry to use.
    #[arg(long)]
    pub area: Option<String>,
    #[arg(long)]
    pub instruction: String,
    /// Context sentence; when empty, "The robot is holding the object." is used.
    #[arg(long, default_value = "")]
    pub context: String,
}

#[cfg(feature = "train")]
#[derive(Debug, Subcommand)]
pub enum PvdmCommand {
    /// Train on a text file (one sentence per line) and write a safetensors model.
    Train(PvdmTrainArgs),
    /// Print the vector of a sentence as JSON, with unknown words and cuts reported.
    Infer(PvdmInferArgs),
    /// Self-retrieval check: re-infer training sentences and rank their own vectors.
    Check(PvdmTrainArgs),
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct PvdmTrainArgs {
    /// Training text, one sentence per line.
    #[arg(long)]
    pub corpus: PathBuf,
    /// Model file to write (train) or nothing (check).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Use only the first N lines.
    #[arg(long)]
    pub lines: Option<usize>,
    #[arg(long, default_value_t = 200)]
    pub dim: usize,
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    #[arg(long, default_value_t = 5)]
    pub min_count: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sentences re-inferred by `check`.
    #[arg(long, default_value_t = 500)]
    pub probes: usize,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct PvdmInferArgs {
    #[arg(long)]
    pub model: PathBuf,
    /// The sentence.
    pub text: String,
}

#[cfg(feature = "train")]
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Generate a data set directory (manifest.json, samples.jsonl, depth/*.png).
    Synth(SynthArgs),
    /// Print the paper's data set tables for a data set and write a contact sheet.
    Stats(StatsArgs),
    /// Compare depth statistics of real reference frames and synthetic frames.
    SensorStats(SensorStatsArgs),
    /// Write a text corpus from the instruction grammar (for the paragraph vectors).
    Corpus(CorpusArgs),
    /// Fit the sensor model's hole and noise parameters to the real reference frames.
    Calibrate(CalibrateArgs),
    /// Measure how the instruction grammar covers real human commands (ALFRED goals).
    LanguageStats(LanguageStatsArgs),
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Directory of the real reference frames.
    #[arg(long, default_value = "../shared/data/depth-reference")]
    pub real: PathBuf,
    /// Synthetic frames rendered per candidate parameter set.
    #[arg(long, default_value_t = 32)]
    pub samples: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Coordinate-descent rounds over the parameters.
    #[arg(long, default_value_t = 2)]
    pub rounds: usize,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct LanguageStatsArgs {
    /// ALFRED goal table (tab-separated, with task_type, parent_target, task_desc).
    #[arg(
        long,
        default_value = "../shared/data/instructions/alfred/alfred_goals.tsv"
    )]
    pub alfred: PathBuf,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output directory; must not exist or be empty (see --force).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// paper (1,282 samples, the paper's furniture) or large (20,000 samples).
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// How sentences meet images: independent (the paper's procedure: furniture and
    /// object drawn at random, the rule labels the pair) or quota (the earlier
    /// generator: sentences redrawn until the slot's class is hit).
    #[arg(long, default_value = "independent")]
    pub pairing: String,
    /// Number of samples (default: the preset's).
    #[arg(long)]
    pub samples: Option<usize>,
    /// calibrated (the Xtion model fitted to the real frames) or ideal (the same
    /// optics without noise, quantization or dropout; for ablations of the
    /// measurement, never for training a model the node runs).
    #[arg(long, default_value = "calibrated")]
    pub sensor: String,
    /// Replace an existing non-empty output directory.
    #[arg(long)]
    pub force: bool,
    /// Do not show a progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct StatsArgs {
    /// The data set directory.
    pub dir: PathBuf,
    /// Where to write the contact sheet PNG (default: DIR/contact_sheet.png).
    #[arg(long)]
    pub sheet: Option<PathBuf>,
    /// Number of samples on the contact sheet.
    #[arg(long, default_value_t = 16)]
    pub sheet_samples: usize,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct SensorStatsArgs {
    /// Directory of the real reference frames.
    #[arg(long, default_value = "../shared/data/depth-reference")]
    pub real: PathBuf,
    /// A generated data set to take synthetic frames from (default: render new ones).
    #[arg(long)]
    pub synthetic: Option<PathBuf>,
    /// Number of synthetic frames.
    #[arg(long, default_value_t = 40)]
    pub samples: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct CorpusArgs {
    /// Output text file, one sentence per line.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1_000_000)]
    pub sentences: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// GAN and CGAN's semi-supervised techniques, J_C's weight and WGAN's clip (off, 0.2
/// and 0.01: the paper's procedure and Arjovsky et al.'s).
#[cfg(feature = "train")]
#[derive(Debug, Clone, Args)]
pub struct GanArgs {
    /// GAN, CGAN: fake is a fifth class of logit 0, so D's real/fake logit is the
    /// log-sum-exp of its class logits (Salimans et al. 2016, section 5).
    #[arg(long)]
    pub k_plus_one: bool,
    /// GAN, CGAN: G matches the mean of D's last trunk layer on real rows (Salimans
    /// et al., section 3.1) instead of minimising -J_S.
    #[arg(long)]
    pub feature_matching: bool,
    /// GAN, CGAN: the real rows' target in equation 3; under 1 is one-sided label
    /// smoothing (Salimans et al., section 3.4, use 0.9).
    #[arg(long, default_value_t = 1.0)]
    pub real_label: f64,
    /// Weight of J_C in J_D = J_S + lambda J_C (tab:param: 0.2).
    #[arg(long, default_value_t = 0.2)]
    pub lambda: f64,
    /// WGAN: the box the critic's weights are clipped to after each step.
    #[arg(long, default_value_t = 0.01)]
    pub wgan_clip: f64,
    /// WGAN: each layer's box is --wgan-clip / sqrt(its inputs) (use about 1.4),
    /// which keeps the scale of a critic without batch norm.
    #[arg(long)]
    pub wgan_clip_fan_in: bool,
}

#[cfg(feature = "train")]
impl GanArgs {
    pub fn improved(&self) -> mmcgan::model::discriminator::Improved {
        mmcgan::model::discriminator::Improved {
            k_plus_one: self.k_plus_one,
            feature_matching: self.feature_matching,
            real_label: self.real_label,
        }
    }
}

/// A finite, positive number of epochs (`--ema-epochs`), refused before anything is
/// trained rather than by the first trial.
#[cfg(feature = "train")]
fn positive_epochs(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(h) if h.is_finite() && h > 0.0 => Ok(h),
        _ => Err(format!("{s:?} is not a positive number of epochs")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synth_arguments_parse_with_defaults() {
        let cli = Cli::try_parse_from(["mmcgan", "dataset", "synth", "--out", "d"]).expect("parse");
        let Command::Dataset(DatasetCommand::Synth(a)) = cli.command else {
            panic!("wrong subcommand")
        };
        assert_eq!(
            (a.seed, a.preset.as_str(), a.samples, a.force),
            (1, "paper", None, false)
        );
        let cli = Cli::try_parse_from([
            "mmcgan",
            "dataset",
            "synth",
            "--out",
            "d",
            "--seed",
            "7",
            "--preset",
            "large",
            "--samples",
            "50",
            "--force",
        ])
        .expect("parse");
        let Command::Dataset(DatasetCommand::Synth(a)) = cli.command else {
            panic!("wrong subcommand")
        };
        assert_eq!(
            (a.seed, a.preset.as_str(), a.samples, a.force),
            (7, "large", Some(50), true)
        );
    }

    #[test]
    fn bad_arguments_are_rejected() {
        assert!(
            Cli::try_parse_from(["mmcgan", "dataset", "synth"]).is_err(),
            "--out is required"
        );
        assert!(
            Cli::try_parse_from([
                "mmcgan",
                "dataset",
                "synth",
                "--out",
                "d",
                "--samples",
                "-3"
            ])
            .is_err()
        );
        assert!(Cli::try_parse_from(["mmcgan", "dataset", "stats"]).is_err());
        let ema = |h: &str| {
            Cli::try_parse_from([
                "mmcgan",
                "train",
                "--data",
                "d",
                "--out",
                "o",
                "--ema-epochs",
                h,
            ])
        };
        assert!(ema("5").is_ok() && ema("0.5").is_ok());
        for bad in ["0", "-1", "NaN", "inf", "five"] {
            assert!(ema(bad).is_err(), "--ema-epochs {bad} accepted");
        }
    }
}
