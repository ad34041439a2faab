import subprocess
import sys

import pytest

import fsgslam

CLASSES = [
    fsgslam.Variant,
    fsgslam.SensorConfig,
    fsgslam.OdometryNoise,
    fsgslam.GridConfig,
    fsgslam.ClusterConfig,
    fsgslam.SplitConfig,
    fsgslam.FitConfig,
    fsgslam.ExtractorConfig,
    fsgslam.WlsmConfig,
    fsgslam.AltOdomConfig,
    fsgslam.EkfConfig,
    fsgslam.PoseGraphConfig,
    fsgslam.LoopMatcherConfig,
    fsgslam.HierarchyConfig,
    fsgslam.PipelineConfig,
]


def flat(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from flat(v, prefix + k + ".")
        else:
            yield prefix + k, v


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_config_round_trips_through_its_dict(cls):
    c = cls()
    c.validate()
    d = c.to_dict()
    assert d and all(hasattr(c, k) for k in d)
    # keyword construction from the dict (nested ones as objects) gives an equal object
    kw = {k: getattr(c, k) for k in d}
    assert cls(**kw) == c
    assert repr(c).startswith(cls.__name__ + "(")
    with pytest.raises(TypeError):
        cls(no_such_field=1)


def test_one_name_and_one_default_for_each_system():
    assert fsgslam.SYSTEMS == ("hierarchical", "paper", "baseline")
    assert fsgslam.DEFAULT_SYSTEM == "hierarchical"
    # PipelineConfig(), Pipeline() and the named constructors agree on the default system.
    assert fsgslam.PipelineConfig() == fsgslam.PipelineConfig.hierarchical()
    assert fsgslam.Pipeline().config == fsgslam.PipelineConfig.for_system(fsgslam.DEFAULT_SYSTEM)
    for name in fsgslam.SYSTEMS:
        c = fsgslam.PipelineConfig.for_system(name)
        assert c.system == name
        assert c == getattr(fsgslam.PipelineConfig, name)()
        assert fsgslam.Pipeline(mode=name).config == c
    with pytest.raises(ValueError, match='unknown system "Paper"'):
        fsgslam.PipelineConfig.for_system("Paper")
    with pytest.raises(ValueError, match="disagrees"):
        fsgslam.Pipeline(fsgslam.PipelineConfig.paper(), mode="hierarchical")
    # The baseline is the paper's one-map comparison: no local maps under it.
    b = fsgslam.PipelineConfig.baseline()
    b.hierarchy.enabled = True
    with pytest.raises(fsgslam.ConfigError, match="hierarchy.enabled"):
        b.validate()


def test_pipeline_config_mirrors_the_paper_defaults():
    c = fsgslam.PipelineConfig.paper()
    assert c != fsgslam.PipelineConfig.baseline()
    d = dict(flat(c.to_dict()))
    assert d["mode"] == "paper"
    assert d["schedule"] == ("every", 10)  # the paper: features every ten FSG cycles
    assert d["sensor.range_mode"] == "8m" and d["sensor.variant.resolution"] == 0.5
    assert d["grid.lambda_"] == c.grid.lambda_
    assert d["ekf.validation"] == "off"
    assert d["extractor.split.method"] == "iepf"
    assert fsgslam.PipelineConfig.baseline().extractor.split.method == "split-and-merge"
    assert fsgslam.ExtractorConfig.baseline() == fsgslam.PipelineConfig.baseline().extractor
    g = c.grid.scaled_to_rate(5.0)
    assert isinstance(g, fsgslam.GridConfig) and g != c.grid


def test_bad_values_raise_typed_errors():
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.GridConfig(cell_size_m=-1.0)
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.WlsmConfig(gate_shrink=0.0)
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.PipelineConfig(schedule=("every", 1))
    with pytest.raises(ValueError):
        fsgslam.PipelineConfig(schedule=("sometimes", 1))
    with pytest.raises(ValueError):
        fsgslam.SensorConfig(range_mode="9m")
    with pytest.raises(ValueError):
        fsgslam.Variant(field_of_view=270)
    with pytest.raises(ValueError):
        fsgslam.EkfConfig(validation="maybe")
    with pytest.raises(TypeError):
        fsgslam.GridConfig(cell_size_m="big")
    assert issubclass(fsgslam.ConfigError, fsgslam.FsgError)
    assert issubclass(fsgslam.InputError, fsgslam.FsgError)
    # a field set after construction is checked by validate() and by the consumer
    c = fsgslam.PipelineConfig()
    c.grid.decay = 2.0
    with pytest.raises(fsgslam.ConfigError):
        c.validate()
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.Pipeline(c)
    c.grid.decay = 0.99
    c.ekf.validation = ("tentative", 2, 5)
    c.validate()
    assert c.to_dict()["ekf"]["validation"] == ("tentative", 2, 5)
    c.schedule = ("travel", 0.5, 0.3)
    fsgslam.Pipeline(c)


def test_sensor_model_from_config():
    c = fsgslam.SensorConfig(range_mode="32m")
    m = fsgslam.SensorModel.from_config(c)
    assert m.config == c
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.SensorModel.from_config(fsgslam.SensorConfig(sigma_r_scale=-1.0))


@pytest.mark.parametrize("name", fsgslam.SYSTEMS)
def test_toml_round_trip_gives_fsg_cli_configs(fsg_cli, name):
    # The file `fsg-cli config` prints, read and written back by Python: the same configuration
    # and, key for key, the same TOML (the CLI's file has comments and another key order).
    text = subprocess.run(
        [fsg_cli, "config", "--mode", name], check=True, capture_output=True, text=True
    ).stdout
    c = fsgslam.PipelineConfig.from_toml(text)
    assert c == fsgslam.PipelineConfig.for_system(name) and c.system == name
    again = c.to_toml()
    assert fsgslam.PipelineConfig.from_toml(again) == c
    if sys.version_info >= (3, 11):
        import tomllib

        assert tomllib.loads(again) == tomllib.loads(text)
    # The enum names are the file's, not the keyword arguments' ('split-and-merge').
    if name == "baseline":
        assert 'method = "split_and_merge"' in again


def test_toml_errors_name_the_key():
    with pytest.raises(ValueError, match="cel_size_m"):
        fsgslam.PipelineConfig.from_toml("[grid]\ncel_size_m = 0.1\n")
    with pytest.raises(fsgslam.ConfigError, match="grid.cell_size_m"):
        fsgslam.PipelineConfig.from_toml("[grid]\ncell_size_m = -1.0\n")
    # A missing key takes the default system's value.
    c = fsgslam.PipelineConfig.from_toml('mode = "paper"\n')
    assert c == fsgslam.PipelineConfig() and c.system == "hierarchical"
