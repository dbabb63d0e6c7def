/PROG  TWO_GROUPS
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "robot on a rail + positioner";
PROG_SIZE	= 812;
CREATE		= DATE 19-05-02  TIME 09:41:10;
MODIFIED	= DATE 19-05-02  TIME 09:44:36;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 3;
MEMORY_SIZE	= 1188;
PROTECT		= READ_WRITE;
TCD:  STACK_SIZE	= 0,
      TASK_PRIORITY	= 50,
      TIME_SLICE	= 0,
      BUSY_LAMP_OFF	= 0,
      ABORT_REQUEST	= 0,
      PAUSE_REQUEST	= 0;
DEFAULT_GROUP	= 1,1,*,*,*;
CONTROL_CODE	= 00000000 00000000;
/APPL
/MN
   1:  UFRAME_NUM=0 ;
   2:  UTOOL_NUM=1 ;
   3:J P[1] 20% FINE    ;
/POS
P[1]{
   GP1:
	UF : 0, UT : 1,
	J1=     0.000 deg,	J2=    10.000 deg,	J3=   -20.000 deg,
	J4=     0.000 deg,	J5=   -70.000 deg,	J6=     0.000 deg,
	E1=  1500.000  mm
   GP2:
	UF : 0, UT : 1,
	J1=    45.000 deg,	J2=     0.000 deg
};
/END
