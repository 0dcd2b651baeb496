from glob import glob

from setuptools import find_packages, setup

package_name = 'fl_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FL learning maintainers',
    maintainer_email='maintainers@users.noreply.onlinefeedbacklinearization.example',
    description='Simulated iiwa 7 plant and the experiment harness (recorder, bag tools).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'container = fl_sim.container:main',
            'plant = fl_sim.plant_node:main',
            'recorder = fl_sim.recorder_node:main',
        ],
    },
)
