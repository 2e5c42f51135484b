"""The machine record that runs and behaviour-policy training write at every start."""

from activerl.machine import cpu_model, machine_record, usable_cpus


def test_cpu_model_reads_the_model_name(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B12\n"
                    "processor\t: 1\nmodel name\t: AMD EPYC 7B12\n")
    assert cpu_model(info) == "AMD EPYC 7B12"


def test_cpu_model_without_cpuinfo_is_still_a_string(tmp_path):
    assert isinstance(cpu_model(tmp_path / "missing"), str) and cpu_model(tmp_path / "missing")


def test_machine_record_names_the_numeric_stack_and_xla_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    record = machine_record()
    assert record["xla_flags"] == "--xla_cpu_multi_thread_eigen=false"
    assert record["jax"] and record["jaxlib"] and record["numpy"] and record["cpu"]
    assert record["cpu_count"] >= 1 and record["time"].endswith("+00:00")
    assert 1 <= record["cpus_usable"] <= record["cpu_count"]


def test_usable_cpus_follow_the_affinity(monkeypatch):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0}, raising=False)
    assert usable_cpus() == 1
