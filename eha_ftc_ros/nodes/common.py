"""Compatibility facade: the node layer is split into params.py (parameter declaration),
guard.py (bad inputs, diagnostics), wire.py (QoS, stamps, hot-topic CDR in and out) and
runtime.py (executor, run_node).  Tools outside nodes/ (replay, tests) still import names from
here; RAW_ALL / SENSORS_ALL are the fully qualified names in the default namespace."""
from __future__ import annotations

from ..core.simulate import Scenario, Setup, initial_state, load_setup, package_config_dir  # noqa: F401
from ..interfaces import topics as _t
from ..interfaces.topics import FRAME_ID  # noqa: F401
from .guard import BadInput, Guard, joint_values, kv, status  # noqa: F401
from .wire import (CLOCK_QOS, DEPTH, DIAG_QOS, ON_DEMAND_REFRESH, QOS, RT_QOS, JointOut, OnDemand,  # noqa: F401
                 PumpOut, Stamper, Vec3Out, data_qos, joint_subscription, pump_subscription,
                 vec3_subscription)
from .params import (GAIN_PARAMS, MODES, T, declare, declare_common, declare_gains, declare_plant_params,  # noqa: F401
                     default_scenario, load, n_samples)
from .runtime import make_executor, run_node, save_lockstep_log, save_npz  # noqa: F401

RAW_ALL = _t.resolve(_t.RAW_ALL)
SENSORS_ALL = _t.resolve(_t.SENSORS_ALL)
