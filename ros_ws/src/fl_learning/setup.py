from glob import glob

from setuptools import find_packages, setup

package_name = 'fl_learning'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FL learning maintainers',
    maintainer_email='maintainers@users.noreply.onlinefeedbacklinearization.example',
    description='FL controller, online GP learner and Gramian dataset nodes, ROS-free core math.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller = fl_learning.controller_node:main',
            'dataset = fl_learning.dataset_node:main',
            'learner = fl_learning.learner_node:main',
        ],
    },
)
