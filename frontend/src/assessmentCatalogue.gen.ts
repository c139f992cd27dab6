// Generated from training/assessments.py by `make openapi` (python -m backend assessment-catalogue). Do not edit.

export interface FmaItemEntry {
  /** The key in fma_items. */
  key: string;
  /** The heading the item sits under on the form; '' when none. */
  group: string;
  name: string;
  /** Allowed scores: 0, 1, 2 (the reflex items of A.I: 0 or 2). */
  scores: number[];
}

export interface FmaSectionEntry {
  key: string;
  label: string;
  /** Part of the motor total A–D (0–66); H and J are optional and apart. */
  motor: boolean;
  maxPoints: number;
  items: FmaItemEntry[];
}

export const FMA_SECTIONS: FmaSectionEntry[] = [
  {
    "key": "A",
    "label": "A. Upper extremity",
    "motor": true,
    "maxPoints": 36,
    "items": [
      {
        "key": "a_reflex_flexors",
        "group": "I. Reflex activity",
        "name": "Flexors: biceps and finger flexors",
        "scores": [
          0,
          2
        ]
      },
      {
        "key": "a_reflex_extensors",
        "group": "I. Reflex activity",
        "name": "Extensors: triceps",
        "scores": [
          0,
          2
        ]
      },
      {
        "key": "a_flexor_shoulder_retraction",
        "group": "II. Volitional movement within synergies — flexor synergy",
        "name": "Shoulder retraction",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_flexor_shoulder_elevation",
        "group": "II. Volitional movement within synergies — flexor synergy",
        "name": "Shoulder elevation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_flexor_shoulder_abduction",
        "group": "II. Volitional movement within synergies — flexor synergy",
        "name": "Shoulder abduction (90°)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_flexor_shoulder_external_rotation",
        "group": "II. Volitional movement within synergies — flexor synergy",
        "name": "Shoulder external rotation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_flexor_elbow_flexion",
        "group": "II. Volitional movement within synergies — flexor synergy",
        "name": "Elbow flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_flexor_forearm_supination",
        "group": "II. Volitional movement within synergies — flexor synergy",
        "name": "Forearm supination",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_extensor_shoulder_adduction",
        "group": "II. Volitional movement within synergies — extensor synergy",
        "name": "Shoulder adduction / internal rotation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_extensor_elbow_extension",
        "group": "II. Volitional movement within synergies — extensor synergy",
        "name": "Elbow extension",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_extensor_forearm_pronation",
        "group": "II. Volitional movement within synergies — extensor synergy",
        "name": "Forearm pronation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_mixing_hand_to_lumbar_spine",
        "group": "III. Volitional movement mixing synergies",
        "name": "Hand to lumbar spine",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_mixing_shoulder_flexion_0_90",
        "group": "III. Volitional movement mixing synergies",
        "name": "Shoulder flexion 0°–90°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_mixing_pronation_supination",
        "group": "III. Volitional movement mixing synergies",
        "name": "Pronation / supination (elbow 90°, shoulder 0°)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_out_shoulder_abduction_0_90",
        "group": "IV. Volitional movement with little or no synergy",
        "name": "Shoulder abduction 0°–90°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_out_shoulder_flexion_90_180",
        "group": "IV. Volitional movement with little or no synergy",
        "name": "Shoulder flexion 90°–180°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_out_pronation_supination",
        "group": "IV. Volitional movement with little or no synergy",
        "name": "Pronation / supination (elbow 0°, shoulder 30°–90° flexion)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "a_normal_reflex_activity",
        "group": "V. Normal reflex activity",
        "name": "Biceps, triceps, finger flexors",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  },
  {
    "key": "B",
    "label": "B. Wrist",
    "motor": true,
    "maxPoints": 10,
    "items": [
      {
        "key": "b_stability_elbow_90",
        "group": "",
        "name": "Stability at 15° dorsiflexion, elbow at 90°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "b_repeated_elbow_90",
        "group": "",
        "name": "Repeated dorsiflexion / volar flexion, elbow at 90°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "b_stability_elbow_0",
        "group": "",
        "name": "Stability at 15° dorsiflexion, elbow at 0°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "b_repeated_elbow_0",
        "group": "",
        "name": "Repeated dorsiflexion / volar flexion, elbow at 0°",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "b_circumduction",
        "group": "",
        "name": "Circumduction",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  },
  {
    "key": "C",
    "label": "C. Hand",
    "motor": true,
    "maxPoints": 14,
    "items": [
      {
        "key": "c_mass_flexion",
        "group": "",
        "name": "Mass flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "c_mass_extension",
        "group": "",
        "name": "Mass extension",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "c_grasp_a_hook",
        "group": "Grasp",
        "name": "a. Hook grasp",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "c_grasp_b_thumb_adduction",
        "group": "Grasp",
        "name": "b. Thumb adduction",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "c_grasp_c_pincer",
        "group": "Grasp",
        "name": "c. Pincer grasp",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "c_grasp_d_cylinder",
        "group": "Grasp",
        "name": "d. Cylinder grasp",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "c_grasp_e_spherical",
        "group": "Grasp",
        "name": "e. Spherical grasp",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  },
  {
    "key": "D",
    "label": "D. Coordination / speed",
    "motor": true,
    "maxPoints": 6,
    "items": [
      {
        "key": "d_tremor",
        "group": "Finger from knee to nose, 5 times",
        "name": "Tremor",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "d_dysmetria",
        "group": "Finger from knee to nose, 5 times",
        "name": "Dysmetria",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "d_time",
        "group": "Finger from knee to nose, 5 times",
        "name": "Time",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  },
  {
    "key": "H",
    "label": "H. Sensation",
    "motor": false,
    "maxPoints": 12,
    "items": [
      {
        "key": "h_light_touch_upper_arm",
        "group": "Light touch",
        "name": "Upper arm",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "h_light_touch_palm",
        "group": "Light touch",
        "name": "Palm of hand",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "h_position_shoulder",
        "group": "Position sense",
        "name": "Shoulder",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "h_position_elbow",
        "group": "Position sense",
        "name": "Elbow",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "h_position_wrist",
        "group": "Position sense",
        "name": "Wrist",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "h_position_thumb",
        "group": "Position sense",
        "name": "Thumb (interphalangeal joint)",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  },
  {
    "key": "JM",
    "label": "J. Passive joint motion",
    "motor": false,
    "maxPoints": 24,
    "items": [
      {
        "key": "jm_shoulder_flexion",
        "group": "Shoulder",
        "name": "Shoulder flexion (0°–180°)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_shoulder_abduction",
        "group": "Shoulder",
        "name": "Shoulder abduction (0°–90°)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_shoulder_external_rotation",
        "group": "Shoulder",
        "name": "Shoulder external rotation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_shoulder_internal_rotation",
        "group": "Shoulder",
        "name": "Shoulder internal rotation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_elbow_flexion",
        "group": "Elbow",
        "name": "Elbow flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_elbow_extension",
        "group": "Elbow",
        "name": "Elbow extension",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_forearm_pronation",
        "group": "Forearm",
        "name": "Forearm pronation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_forearm_supination",
        "group": "Forearm",
        "name": "Forearm supination",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_wrist_flexion",
        "group": "Wrist",
        "name": "Wrist flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_wrist_extension",
        "group": "Wrist",
        "name": "Wrist extension",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_finger_flexion",
        "group": "Fingers",
        "name": "Finger flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jm_finger_extension",
        "group": "Fingers",
        "name": "Finger extension",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  },
  {
    "key": "JP",
    "label": "J. Joint pain",
    "motor": false,
    "maxPoints": 24,
    "items": [
      {
        "key": "jp_shoulder_flexion",
        "group": "Shoulder",
        "name": "Shoulder flexion (0°–180°)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_shoulder_abduction",
        "group": "Shoulder",
        "name": "Shoulder abduction (0°–90°)",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_shoulder_external_rotation",
        "group": "Shoulder",
        "name": "Shoulder external rotation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_shoulder_internal_rotation",
        "group": "Shoulder",
        "name": "Shoulder internal rotation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_elbow_flexion",
        "group": "Elbow",
        "name": "Elbow flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_elbow_extension",
        "group": "Elbow",
        "name": "Elbow extension",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_forearm_pronation",
        "group": "Forearm",
        "name": "Forearm pronation",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_forearm_supination",
        "group": "Forearm",
        "name": "Forearm supination",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_wrist_flexion",
        "group": "Wrist",
        "name": "Wrist flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_wrist_extension",
        "group": "Wrist",
        "name": "Wrist extension",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_finger_flexion",
        "group": "Fingers",
        "name": "Finger flexion",
        "scores": [
          0,
          1,
          2
        ]
      },
      {
        "key": "jp_finger_extension",
        "group": "Fingers",
        "name": "Finger extension",
        "scores": [
          0,
          1,
          2
        ]
      }
    ]
  }
];

export const FMA_MOTOR_MAX = 66;

export const ASHWORTH_GRADES = [
  "0",
  "1",
  "1+",
  "2",
  "3",
  "4"
] as const;

export const ASHWORTH_SIDES = [
  "left",
  "right"
] as const;

export const ASHWORTH_MUSCLE_GROUPS: string[] = [
  "shoulder adductors / internal rotators",
  "elbow flexors",
  "elbow extensors",
  "forearm pronators",
  "forearm supinators",
  "wrist flexors",
  "wrist extensors",
  "finger flexors",
  "finger extensors",
  "thumb flexors / adductors"
];
