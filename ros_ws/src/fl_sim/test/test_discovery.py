"""The Fast DDS profile the graph runs with says what fl_sim.discovery states of it."""

import os
import xml.etree.ElementTree as ElementTree

from fl_sim import discovery

NAMESPACE = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_the_installed_profile_announces_participants_at_the_stated_period():
    root = ElementTree.parse(discovery.profiles_file()).getroot()
    participant, = root.findall('dds:participant', NAMESPACE)
    assert participant.get('is_default_profile') == 'true'
    period = participant.find('dds:rtps/dds:builtin/dds:discovery_config/dds:leaseAnnouncement',
                              NAMESPACE)
    seconds = (int(period.find('dds:sec', NAMESPACE).text)
               + int(period.find('dds:nanosec', NAMESPACE).text) * 1e-9)
    assert seconds == discovery.ANNOUNCEMENT_PERIOD


def test_the_test_environment_runs_with_the_project_profile():
    # scripts/env.sh sets it: the graph tests' discovery waits rely on the 0.5 s announcements
    assert os.path.samefile(os.environ[discovery.PROFILES_FILE_VARIABLE],
                            discovery.profiles_file())


def test_a_profile_named_by_the_environment_is_kept(monkeypatch, tmp_path):
    own = tmp_path / 'own.xml'
    monkeypatch.setenv(discovery.PROFILES_FILE_VARIABLE, str(own))
    discovery.use_project_profiles()
    assert os.environ[discovery.PROFILES_FILE_VARIABLE] == str(own)
    monkeypatch.delenv(discovery.PROFILES_FILE_VARIABLE)
    discovery.use_project_profiles()
    assert os.environ[discovery.PROFILES_FILE_VARIABLE] == str(discovery.profiles_file())
