// Generated from training/catalogue.py by `make openapi` (python -m backend metric-catalogue). Do not edit.

export interface MetricEntry {
  /** Column and JSON key at the public edge; the unit is in the name. */
  key: string;
  /** Plain words, shown first. */
  label: string;
  /** The paper's symbol, shown after the words; '' when there is none. */
  symbol: string;
  /** Unit as the data dictionary writes it (deg, deg/s, 0–100, 1, %). */
  unit: string;
  /** Unit as the pages show it ('°', '°/s'); '' for none. */
  displayUnit: string;
  better: 'higher' | 'lower';
  source: string;
  definition: string;
  explanation: string;
  /** Shown on the dashboards and the session report, offered for cohorts. */
  dashboard: boolean;
  needsTorques: boolean;
  decimals: number;
}

export const METRIC_CATALOGUE = {
  score: {
    key: "score",
    label: "Score",
    symbol: "",
    unit: "0–100",
    displayUnit: "0–100",
    better: "higher",
    source: "[LI] Eq. 22, [LI13] Eq. 1",
    definition: "100 − 40·θ_rms/(2d/3), θ_rms = RMS(θ_ref − θ_s), clamped; 60 = pass",
    explanation: "How closely the handle followed the moving target: 100 is perfect tracking, 60 is a pass. It falls as the average distance from the target grows.",
    dashboard: true,
    needsTorques: false,
    decimals: 1,
  },
  theta_bar_deg: {
    key: "theta_bar_deg",
    label: "Mean band error",
    symbol: "θ̄",
    unit: "deg",
    displayUnit: "°",
    better: "lower",
    source: "[LI] Eq. 23, 26",
    definition: "mean band error θ̄ = mean(δθ), δθ = distance outside the band",
    explanation: "On average, how far the handle was outside the target band. 0 means it stayed inside the band the whole task.",
    dashboard: true,
    needsTorques: false,
    decimals: 2,
  },
  theta_sd_deg: {
    key: "theta_sd_deg",
    label: "Band error spread",
    symbol: "θ_SD",
    unit: "deg",
    displayUnit: "°",
    better: "lower",
    source: "[LI] Eq. 24",
    definition: "band RMS error θ_SD = sqrt(mean(δθ²))",
    explanation: "The root-mean-square of the distance outside the band: large when the handle left the band far or often. (The paper calls it SD; it is an RMS.)",
    dashboard: true,
    needsTorques: false,
    decimals: 2,
  },
  omega_sd_dps: {
    key: "omega_sd_dps",
    label: "Speed error",
    symbol: "ω_SD",
    unit: "deg/s",
    displayUnit: "°/s",
    better: "lower",
    source: "[LI] Eq. 25",
    definition: "velocity RMS error ω_SD = RMS(ω_ref − ω_s)",
    explanation: "The root-mean-square difference between the target speed and the handle speed.",
    dashboard: true,
    needsTorques: false,
    decimals: 2,
  },
  theta_md_deg: {
    key: "theta_md_deg",
    label: "Mean position deviation",
    symbol: "θ_MD",
    unit: "deg",
    displayUnit: "°",
    better: "lower",
    source: "[LI] Eq. 27",
    definition: "θ_MD = mean |(θ_ref − θ_s)·cos α|, α = arctan ω_ref",
    explanation: "The average distance between the target and the handle, measured across the target's path.",
    dashboard: false,
    needsTorques: false,
    decimals: 2,
  },
  omega_md_dps: {
    key: "omega_md_dps",
    label: "Mean speed deviation",
    symbol: "ω_MD",
    unit: "deg/s",
    displayUnit: "°/s",
    better: "lower",
    source: "[LI] Eq. 28",
    definition: "ω_MD = mean |ω_ref − ω_s|",
    explanation: "The average difference between the target speed and the handle speed.",
    dashboard: false,
    needsTorques: false,
    decimals: 2,
  },
  theta_rms_deg: {
    key: "theta_rms_deg",
    label: "Tracking error",
    symbol: "θ_rms",
    unit: "deg",
    displayUnit: "°",
    better: "lower",
    source: "[LI] Eq. 22",
    definition: "θ_rms = RMS(θ_ref − θ_s), the score's input",
    explanation: "The root-mean-square distance between the target and the handle; the score is computed from it.",
    dashboard: false,
    needsTorques: false,
    decimals: 2,
  },
  max_gap_deg: {
    key: "max_gap_deg",
    label: "Largest gap between the hands",
    symbol: "",
    unit: "deg",
    displayUnit: "°",
    better: "lower",
    source: "[LI] §3.3.4",
    definition: "master–slave tracking error max |θ1 − θ2|",
    explanation: "The largest difference between the two handles' angles during the task.",
    dashboard: false,
    needsTorques: false,
    decimals: 2,
  },
  max_gap_dps: {
    key: "max_gap_dps",
    label: "Largest speed gap between the hands",
    symbol: "",
    unit: "deg/s",
    displayUnit: "°/s",
    better: "lower",
    source: "[LI] §3.3.4",
    definition: "master–slave tracking error max |ω1 − ω2|",
    explanation: "The largest difference between the two handles' speeds during the task.",
    dashboard: false,
    needsTorques: false,
    decimals: 2,
  },
  rom_deg: {
    key: "rom_deg",
    label: "Range of motion used",
    symbol: "ROM",
    unit: "deg",
    displayUnit: "°",
    better: "higher",
    source: "[KIM] Eq. 5",
    definition: "range of motion max θ_s − min θ_s",
    explanation: "The largest minus the smallest handle angle reached during the task.",
    dashboard: true,
    needsTorques: false,
    decimals: 1,
  },
  travel_deg: {
    key: "travel_deg",
    label: "Travel distance",
    symbol: "",
    unit: "deg",
    displayUnit: "°",
    better: "higher",
    source: "[KIM] Eq. 6",
    definition: "travel distance Σ|Δθ_s|",
    explanation: "How far the handle moved in total during the task, adding up every back-and-forth movement.",
    dashboard: true,
    needsTorques: false,
    decimals: 0,
  },
  efficiency_index: {
    key: "efficiency_index",
    label: "Efficiency index",
    symbol: "EI",
    unit: "1",
    displayUnit: "",
    better: "higher",
    source: "[KIM] Eq. 10–12",
    definition: "1-DOF efficiency index, mean over the task (docs/metrics.md)",
    explanation: "From 0 to 1: high when both handles move together, close to the target and while actually moving; it falls with a gap between the hands, a large tracking error, or pauses.",
    dashboard: true,
    needsTorques: false,
    decimals: 3,
  },
  force_sensing_coefficient: {
    key: "force_sensing_coefficient",
    label: "Force sensing coefficient",
    symbol: "λ_T",
    unit: "1",
    displayUnit: "",
    better: "higher",
    source: "[LI] Eq. 16",
    definition: "λ_T: slope of T_in on T_out (torque channels only)",
    explanation: "How much of a change of the load torque at the driven handle is felt at the driving one; only with torque channels.",
    dashboard: false,
    needsTorques: true,
    decimals: 3,
  },
  eta_e_pct: {
    key: "eta_e_pct",
    label: "Energy recycling efficiency",
    symbol: "η_E",
    unit: "%",
    displayUnit: "%",
    better: "higher",
    source: "[LI] Eq. 13",
    definition: "energy recycling efficiency η_E (torque channels only)",
    explanation: "The share of the slave motor's power that the subject's own movement supplies; only with torque channels.",
    dashboard: false,
    needsTorques: true,
    decimals: 1,
  },
  eta_sys_pct: {
    key: "eta_sys_pct",
    label: "System efficiency",
    symbol: "η_sys",
    unit: "%",
    displayUnit: "%",
    better: "higher",
    source: "[LI] Eq. 20",
    definition: "system efficiency η_sys (torque channels only)",
    explanation: "Output power over input power of the whole rig; only with torque channels.",
    dashboard: false,
    needsTorques: true,
    decimals: 1,
  },
} as const satisfies Record<string, MetricEntry>;

export type MetricKey = keyof typeof METRIC_CATALOGUE;

/** The dashboards' metrics, in display order. */
export const DASHBOARD_METRICS = ["score", "theta_bar_deg", "theta_sd_deg", "omega_sd_dps", "rom_deg", "travel_deg", "efficiency_index"] as const;

export type DashboardMetricKey = (typeof DASHBOARD_METRICS)[number];

/** Compared first vs last task of a phase ([LI] Table VI) and by Hotelling's T². */
export const PHASE_CHANGE_KEYS = ["theta_bar_deg", "theta_sd_deg", "omega_sd_dps"] as const;
