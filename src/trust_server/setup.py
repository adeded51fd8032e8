from setuptools import find_packages, setup

package_name = 'trust_server'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mhmr developers',
    maintainer_email='mhmr@example.com',
    description='The mhmr trust server',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'trust_server_node = trust_server.node:main',
        ],
    },
)
