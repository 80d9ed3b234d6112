"""Parameters: typed structures, paper defaults, ROS-style YAML loading and validation.

The package along its jobs, everything importable from ``ndsmc_core.params``:

- :mod:`~ndsmc_core.params.engine`: :class:`ParamSpec`, dataclasses generated from
  specs, the check of a change parameter by parameter;
- :mod:`~ndsmc_core.params.paper`: the paper's parameters (Section 7), their
  dataclasses (:class:`CommonParams` ...) and :data:`SPECS`, every node's specs, complete;
  :func:`paper_overlay` the paper's values where the project's defaults differ;
- :mod:`~ndsmc_core.params.graph`: the loop nodes' graph-level settings (input gates,
  watchdog, start-up, QoS, diagnostics);
- :mod:`~ndsmc_core.params.recorder`: the recorder's settings;
- :mod:`~ndsmc_core.params.viewer`: the viewer's settings;
- :mod:`~ndsmc_core.params.schedule_entries`: the text of the ``schedule`` parameter;
- :mod:`~ndsmc_core.params.loading`: parameter files, the builders with the cross-field
  rules, live changes (:func:`apply_changes`), :func:`node_settings` and
  :func:`validate_node` (pre-flight).
"""

from .engine import (check_change, DT, ParameterError, ParamSpec, ROS_TYPES, spec_dataclass,
                     specs_of)
from .graph import AUTOSTART
from .loading import (apply_changes, as_ros_values, check_cross, common_params,
                      controller_params, flatten, load, load_texts, node_settings,
                      NodeSettings,
                      observer_params, ParamValues, plant_params, validate_node)
from .paper import (ALL_NODES, check_model_params, COMMON_SECTION, COMMON_SPECS, CommonParams,
                    CONTROLLER_SPECS, ControllerParams, declared_model_specs, defaults,
                    DERIVATIVES,
                    GRAPH_SPECS, LAWS, model_specs, MODELS, MODES, NODE_NAMES, OBSERVER_SPECS,
                    ObserverParams, owner_of, PAPER_MODELS, paper_overlay, paper_params,
                    parse_schedule, PLANT_PARAM_TYPES,
                    PLANT_PREFIX, PLANT_SPECS, PlantParams, PREDICTS, RECORDER, ROS_BUILTIN,
                    SPECS, STARTS, SWITCHINGS, TIMINGS, VIEWER)
from .recorder import qos_overrides_refusal, RECORDER_SPECS
from .viewer import VIEWER_SPECS

__all__ = [
    'DT', 'ParameterError', 'ParamSpec', 'CommonParams', 'PlantParams', 'ObserverParams',
    'ControllerParams', 'SPECS', 'COMMON_SECTION', 'NODE_NAMES', 'ParamValues', 'load',
    'common_params', 'plant_params', 'observer_params', 'controller_params', 'defaults', 'MODES',
    'LAWS', 'DERIVATIVES', 'MODELS', 'PAPER_MODELS', 'TIMINGS', 'SWITCHINGS', 'STARTS',
    'PREDICTS',
    'apply_changes',
    'check_cross', 'specs_of', 'spec_dataclass', 'owner_of', 'RECORDER', 'RECORDER_SPECS',
    'ALL_NODES', 'qos_overrides_refusal', 'check_change', 'ROS_TYPES', 'ROS_BUILTIN',
    'COMMON_SPECS', 'PLANT_SPECS', 'OBSERVER_SPECS', 'CONTROLLER_SPECS', 'GRAPH_SPECS',
    'AUTOSTART', 'NodeSettings', 'node_settings', 'as_ros_values', 'validate_node', 'flatten',
    'parse_schedule', 'load_texts', 'model_specs', 'check_model_params', 'declared_model_specs',
    'PLANT_PREFIX', 'PLANT_PARAM_TYPES', 'VIEWER', 'VIEWER_SPECS', 'paper_overlay',
    'paper_params',
]
